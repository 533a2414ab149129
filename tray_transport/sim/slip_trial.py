"""One simulated execution without ROS: the tray physics along the executed motion, then its sound.

Split in two so that the physics (the slow part, and the ground truth) is computed once per
motion and objects and heard under many microphone conditions:

- `simulate_physics` steps tray_transport.sim.tray_physics.TrayPhysics at `rate` Hz along the
  executed motion (the JTC's interpolation, as the mock arm runs it; the arm at rest `lead` s
  before and `tail` s after) and keeps what drives a microphone (tray speed, acceleration and
  jerk, the fastest joint's speed, each object's normal force and slip speed) and the truth
  (slip onsets and intervals, displacement), as tray_transport.sim.workcell does;
- `render_sim_trial` renders the synthetic microphone (tray_transport.sim.contact_mic) over
  it, with knocks and noise bursts placed where asked, and, with `sbr_db`, the slip noise
  scaled so that the trial's first slip episode has exactly that slip-to-background ratio
  (power in SBR_BAND over the episode, slip noise against everything else but the slip's
  clicks). A slip episode is a run of sliding intervals of any object with gaps < EPISODE_GAP_S
  (vibration makes an object stick and slip again within milliseconds).

Times are s from the motion start; audio sample k is at audio_start + k / sample_rate.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import Interpolant, JointTrajectoryData, sample
from tray_transport.physics.inertial import inertial_kinematics
from tray_transport.physics.tray_motion import robot_tray_motion
from tray_transport.sim.contact_mic import SBR_BAND, ContactMic, ContactMicConfig, MicDrive
from tray_transport.sim.tray_physics import NO_VIBRATION, ObjectTruth, TrayPhysics, VibrationModel

EPISODE_GAP_S = 0.02  # s: sliding intervals closer than this are one slip episode
MIN_DISPLACEMENT_MM = 0.5  # a slip that moved its object less is not counted as heard or missed


@dataclasses.dataclass
class PhysicsRun:
    """The physics of one execution at `rate` Hz, times from the motion start (s)."""

    times: np.ndarray  # (K,) s
    tray_speed: np.ndarray  # (K,) m/s
    tray_acceleration: np.ndarray  # (K,) m/s^2, classical
    tray_jerk: np.ndarray  # (K,) m/s^3
    joint_speed: np.ndarray  # (K,) rad/s, the fastest joint
    normal_force: np.ndarray  # (K, m) N, each object's, from the contact
    slip_speed: np.ndarray  # (K, m) m/s, each object's relative speed on the tray
    transitions: list[tuple[float, float]]  # (time s, normal force N) of every stick-slip and slip-stick change
    truth: list[ObjectTruth]
    objects: list[TransportedObject]
    duration: float  # s, the motion's

    def episodes(self) -> list[tuple[float, float]]:
        """Slip episodes (start, end) s of all objects, merged across gaps < EPISODE_GAP_S, in time order."""
        intervals = sorted(i for item in self.truth for i in item.sliding_intervals)
        merged: list[list[float]] = []
        for start, end in intervals:
            if merged and start - merged[-1][1] < EPISODE_GAP_S:
                merged[-1][1] = max(merged[-1][1], end)
            else:
                merged.append([start, end])
        return [(a, b) for a, b in merged]

    def first_onset(self) -> float | None:
        """The first slip onset of any object, s."""
        onsets = [t for item in self.truth for t in item.slip_onsets]
        return min(onsets) if onsets else None

    def first_slipper(self) -> int | None:
        onsets = [(min(item.slip_onsets), j) for j, item in enumerate(self.truth) if item.slip_onsets]
        return min(onsets)[1] if onsets else None

    def max_displacement_mm(self) -> float:
        return max((item.final_displacement_mm for item in self.truth), default=0.0)

    @property
    def slid(self) -> bool:
        """Whether some object slid at least MIN_DISPLACEMENT_MM (a slip to be heard)."""
        return self.first_onset() is not None and self.max_displacement_mm() >= MIN_DISPLACEMENT_MM


def simulate_physics(
    robot: TrayRobot,
    executed: JointTrajectoryData,
    objects: Sequence[TransportedObject],
    vibration: VibrationModel = NO_VIBRATION,
    kinetic_ratio: float = 0.8,
    rate: float = 2000.0,
    lead: float = 0.2,
    tail: float = 0.3,
) -> PhysicsRun:
    """The tray physics along `executed` (t = 0 at its start, columns in robot.joint_names order).

    Without objects only the tray's motion is needed: it is computed at once (batched forward
    kinematics, the same quantities as robot_tray_motion's).
    """
    if not objects:
        return _object_free(robot, executed, rate, lead, tail)
    interpolant = Interpolant(executed)
    physics = TrayPhysics(list(objects), robot.tray_radius, vibration, kinetic_ratio, rate)
    masses = np.array([o.mass for o in objects], dtype=float)
    steps = int(math.ceil((lead + executed.duration + tail) * rate))
    times = -lead + np.arange(steps + 1) / rate
    speed, acceleration, jerk, joint = (np.zeros(steps + 1) for _ in range(4))
    normal, slip = np.zeros((steps + 1, len(objects))), np.zeros((steps + 1, len(objects)))
    transitions = []
    previous = None
    for k, t in enumerate(times):
        q, qd, qdd = interpolant.at(max(float(t), 0.0)) if t >= 0.0 else interpolant.at(0.0)
        if t < 0.0:
            qd, qdd = np.zeros_like(qd), np.zeros_like(qdd)
        motion = robot_tray_motion(robot, q, qd, qdd)
        was_sliding = physics.sliding.copy()
        physics.step(motion, float(t))
        pressed = masses * physics.pressed
        for j in np.flatnonzero(physics.sliding != was_sliding):
            transitions.append((float(t), float(pressed[j])))
        speed[k] = np.linalg.norm(motion.velocity)
        acceleration[k] = np.linalg.norm(motion.acceleration)
        jerk[k] = 0.0 if previous is None else np.linalg.norm(motion.acceleration - previous) * rate
        previous = motion.acceleration
        joint[k] = np.abs(qd).max()
        normal[k] = pressed
        slip[k] = np.linalg.norm(physics.velocity, axis=1) * physics.sliding
    return PhysicsRun(
        times,
        speed,
        acceleration,
        jerk,
        joint,
        normal,
        slip,
        transitions,
        physics.truth(),
        list(objects),
        executed.duration,
    )


def _object_free(robot: TrayRobot, executed: JointTrajectoryData, rate: float, lead: float, tail: float) -> PhysicsRun:
    steps = int(math.ceil((lead + executed.duration + tail) * rate))
    times = -lead + np.arange(steps + 1) / rate
    q, qd, qdd = sample(executed, np.maximum(times, 0.0))
    qd[times < 0.0], qdd[times < 0.0] = 0.0, 0.0
    kin = inertial_kinematics(robot, q, qd, qdd, np.zeros((1, 3)), derivatives=False)
    classical = kin.acceleration[:, 0, :] + robot.model.gravity.linear
    jerk = np.zeros(len(times))
    jerk[1:] = np.linalg.norm(np.diff(classical, axis=0), axis=1) * rate
    empty = np.zeros((len(times), 0))
    return PhysicsRun(
        times,
        np.linalg.norm(kin.velocity[:, 0, :], axis=1),
        np.linalg.norm(classical, axis=1),
        jerk,
        np.abs(qd).max(axis=1),
        empty,
        empty.copy(),
        [],
        [],
        [],
        executed.duration,
    )


@dataclasses.dataclass
class Trial:
    """One heard execution."""

    audio: np.ndarray  # int16 samples
    audio_start: float  # s, time of audio[0] from the motion start (negative: before)
    sample_rate: int
    physics: PhysicsRun
    knocks: list[float] = dataclasses.field(default_factory=list)  # s, knock times
    bursts: list[tuple[float, float]] = dataclasses.field(default_factory=list)  # (start, duration) s
    sbr_db: float | None = None  # the first slip episode's SBR as rendered (None: no slip)


def band_power(x: np.ndarray, sample_rate: int, band=SBR_BAND) -> float:
    """Mean power of x in `band` (Hz), full scale^2: the sum of its periodogram over the band (a sharp band)."""
    if len(x) == 0:
        return 0.0
    spectrum = np.fft.rfft(np.asarray(x, dtype=float))
    frequencies = np.fft.rfftfreq(len(x), 1.0 / sample_rate)
    inside = (frequencies >= band[0]) & (frequencies <= band[1])
    return float(2.0 * np.sum(np.abs(spectrum[inside]) ** 2) / len(x) ** 2)


def render_sim_trial(
    physics: PhysicsRun,
    config: ContactMicConfig,
    seed: int,
    sbr_db: float | None = None,
    knocks: Sequence[tuple[float, float]] = (),
    bursts: Sequence[tuple[float, float, float]] = (),
) -> Trial:
    """The microphone over a physics run.

    knocks: (time s, peak full scale); bursts: (start s, duration s, RMS full scale). With
    `sbr_db`, the slip noise of the whole trial is scaled by one factor so that the first
    slip episode's SBR in SBR_BAND is `sbr_db` (config.slip_to_background_db is then ignored).
    """
    fs = config.sample_rate
    if sbr_db is not None:
        config = dataclasses.replace(config, slip_to_background_db=None, friction_gain=1.0)
    mic = ContactMic(config, seed)
    start = physics.times[0]
    n = int(math.floor((physics.times[-1] - start) * fs))
    sample_times = start + np.arange(n) / fs
    friction = np.sum(physics.normal_force * physics.slip_speed**config.slip_exponent, axis=1)
    values = [
        np.interp(sample_times, physics.times, x)
        for x in (physics.tray_speed, physics.tray_jerk, physics.joint_speed, friction, physics.tray_acceleration)
    ]
    for t, force in physics.transitions:
        mic.add_burst(int(round((t - start) * fs)), force)
    for t, peak in knocks:
        mic.add_knock(int(round((t - start) * fs)), peak)
    for t, duration, rms in bursts:
        mic.add_noise_burst(int(round((t - start) * fs)), duration, rms)
    components = mic.render_components(MicDrive(*values))
    scale, rendered_sbr = 1.0, None
    episodes = physics.episodes()
    if episodes:
        a, b = (int(round((t - start) * fs)) for t in episodes[0])
        b = max(b, a + 1)
        background = band_power((components.gain * (components.background + components.floor))[a:b], fs)
        slip = band_power((components.gain * components.friction)[a:b], fs)
        if sbr_db is not None and slip > 0.0:
            scale = math.sqrt(10 ** (sbr_db / 10) * background / slip)
        rendered_sbr = 10 * math.log10(max(scale**2 * slip, 1e-30) / max(background, 1e-30))
    return Trial(
        components.mixed(scale),
        float(start),
        fs,
        physics,
        [t for t, _ in knocks],
        [(t, d) for t, d, _ in bursts],
        rendered_sbr,
    )
