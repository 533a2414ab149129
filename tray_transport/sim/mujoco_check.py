"""Cross-check of the tray physics against MuJoCo on the same tray motion.

The tray is a body welded to a mocap target that follows the commanded motion (a bare
mocap body would give the contact no velocity); the object is a box with a free joint on
it. Elliptic friction cones, impratio 10, the Newton solver with a tight tolerance, a 0.5 ms
step. MuJoCo has one friction coefficient, so the comparison uses mu_k = mu_s.
MuJoCo is a test and benchmark dependency only.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.physics.tray_motion import TrayMotionSample
from tray_transport.sim.tray_physics import TrayPhysics, simulate

_MODEL = """
<mujoco model="tray_check">
  <option timestep="{timestep}" cone="elliptic" impratio="{impratio}" solver="Newton" tolerance="1e-12"
          iterations="200" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="target" mocap="true" pos="0 0 0.5"/>
    <body name="tray" pos="0 0 0.5">
      <freejoint/>
      <geom type="box" size="0.15 0.15 0.005" pos="0 0 -0.005" mass="2.0" friction="{mu} 0.005 0.0001"/>
    </body>
    <body name="object" pos="0 0 {object_z}">
      <freejoint/>
      <geom type="box" size="0.02 0.02 0.02" mass="0.1" friction="{mu} 0.005 0.0001"/>
    </body>
  </worldbody>
  <equality>
    <weld body1="target" body2="tray" solref="0.002 1"/>
  </equality>
</mujoco>
"""


@dataclasses.dataclass
class SlideComparison:
    acceleration: float  # m/s^2, horizontal, of the tray
    mu: float
    mujoco_mm: float  # object displacement relative to the tray after the motion, mm
    tray_physics_mm: float


def mujoco_slide(
    mu: float, acceleration: float, duration: float, timestep: float = 5e-4, impratio: float = 10.0
) -> float:
    """Object displacement relative to the tray (mm) after `duration` s of constant horizontal
    tray acceleration, in MuJoCo. The object first settles on the still tray for 0.3 s."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        _MODEL.format(timestep=timestep, impratio=impratio, mu=mu, object_z=0.5 + 0.0205)
    )
    data = mujoco.MjData(model)
    tray, obj = model.body("tray").id, model.body("object").id
    settle = int(round(0.3 / timestep))
    for _ in range(settle):
        mujoco.mj_step(model, data)
    start = data.xpos[obj] - data.xpos[tray]
    for k in range(1, int(round(duration / timestep)) + 1):
        t = k * timestep
        data.mocap_pos[0] = [0.5 * acceleration * t * t, 0.0, 0.5]
        mujoco.mj_step(model, data)
    relative = (data.xpos[obj] - data.xpos[tray]) - start
    return float(1e3 * np.linalg.norm(relative[:2]))


def tray_physics_slide(mu: float, acceleration: float, duration: float, rate: float = 2000.0) -> float:
    """The same motion in TrayPhysics with mu_k = mu_s (mm)."""
    physics = TrayPhysics([TransportedObject("box", (0.0, 0.0, 0.02), mu)], 0.15, kinetic_ratio=1.0, rate=rate)
    times = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    a = np.array([acceleration, 0.0, 0.0])
    samples = [TrayMotionSample(np.eye(3), a * t, a, np.zeros(3), np.zeros(3)) for t in times]
    return simulate(physics, samples, times)[0].final_displacement_mm


def compare(mu: float, accelerations, duration: float = 0.25) -> list[SlideComparison]:
    return [
        SlideComparison(a, mu, mujoco_slide(mu, a, duration), tray_physics_slide(mu, a, duration))
        for a in accelerations
    ]
