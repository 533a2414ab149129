"""Benchmark scenarios: which objects ride on each held-out motion, and the cached physics of each.

On a line, the object sits at the tray's centre (as in the collection); on a planner motion,
at the centroid it was planned for, with a true mu_s below the one planned for by a factor drawn
in [0.95, 1.5] (the planner's model was too optimistic, as Coulomb is at speed), so that some
executions slide and some do not. The tray physics has the workcell's vibration (alpha_true
falls with speed), and its ground truth (slip onsets, displacement) is what heard slips are
scored against. Physics runs are cached under cache/physics/ (pickle), keyed by motion and objects.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle

import numpy as np

from bench.hearing.motions import CACHE_DIR, Motion
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.sim.slip_trial import PhysicsRun, simulate_physics
from tray_transport.sim.tray_physics import VibrationModel

PHYSICS_LEAD_S = 0.2
PHYSICS_TAIL_S = 0.3


def objects_for(motion: Motion, index: int) -> list[TransportedObject]:
    rng = np.random.default_rng(10_000 + index)
    if motion.kind == "planner_arc":
        factor = float(rng.uniform(0.95, 1.5))
        return [TransportedObject("cube", tuple(motion.info["centroid"]), motion.info["mu_plan"] / factor, 0.1, "PLA")]
    mu = float(rng.choice([0.17, 0.21, 0.3]))
    return [TransportedObject("cube", (0.0, 0.0, 0.025), mu, 0.1, "PLA")]


def physics_for(robot: TrayRobot, motion: Motion, objects, vibration: VibrationModel = VibrationModel()) -> PhysicsRun:
    described = json.dumps([[dataclasses.asdict(o) for o in objects], dataclasses.asdict(vibration)], sort_keys=True)
    key = hashlib.sha1(motion.executed.positions.tobytes() + described.encode()).hexdigest()[:16]
    path = CACHE_DIR / "physics" / f"{motion.name}_{key}.pkl"
    if path.exists():
        with open(path, "rb") as stream:
            return pickle.load(stream)
    run = simulate_physics(robot, motion.executed, objects, vibration, lead=PHYSICS_LEAD_S, tail=PHYSICS_TAIL_S)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp")
    with open(temporary, "wb") as stream:
        pickle.dump(run, stream)
    temporary.rename(path)
    return run
