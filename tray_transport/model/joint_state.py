"""Checks on sensor_msgs/JointState fields (as plain values) before the arm's state is used."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike


class BadJointState(ValueError):
    """A JointState that cannot be used; the message names the field."""


class JointStateCheck:
    """Checks sensor_msgs/JointState fields in arrival order and maps them to `joint_names`.

    Refused (BadJointState): missing or duplicate joint names, positions or velocities of
    another length than name (velocities may be empty), non-finite values, and a stamp (ns)
    earlier than the last accepted one (out of order) while that one is less than
    `restart_after` s old; after such a silence an earlier stamp is a restarted publisher
    (a simulated clock starts again) and is accepted. Extra joints are ignored.
    """

    def __init__(self, joint_names: Sequence[str], restart_after: float = 0.5):
        self.joint_names = tuple(joint_names)
        self.restart_after = restart_after
        self._last_stamp_ns: int | None = None
        self._last_arrival = -math.inf
        self._checked_names: tuple[tuple[str, ...], list[int]] | None = None  # the last good name list, its index

    def check(
        self,
        stamp_ns: int,
        names: Sequence[str],
        positions: ArrayLike,
        velocities: ArrayLike = (),
        arrival: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(positions in rad, velocities in rad/s or None) in `joint_names` order; arrival in s (monotonic)."""
        names = tuple(names)
        if self._checked_names is not None and self._checked_names[0] == names:
            index = self._checked_names[1]  # a publisher sends the same names every time: checked once
        else:
            index = self._index(names)
        if len(positions) != len(names):
            raise BadJointState(f"{len(positions)} positions for {len(names)} names")
        if len(velocities) not in (0, len(names)):
            raise BadJointState(f"{len(velocities)} velocities for {len(names)} names")
        q = np.asarray(positions, dtype=float)[index]
        qd = np.asarray(velocities, dtype=float)[index] if len(velocities) else None
        if not np.isfinite(q).all() or (qd is not None and not np.isfinite(qd).all()):
            raise BadJointState("non-finite position or velocity")
        recent = arrival - self._last_arrival <= self.restart_after
        if self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns and recent:
            raise BadJointState(
                f"header.stamp {(self._last_stamp_ns - stamp_ns) * 1e-6:.3f} ms before the previous state's: "
                "out of order"
            )
        self._last_stamp_ns, self._last_arrival = stamp_ns, arrival
        return q, qd

    def _index(self, names: tuple[str, ...]) -> list[int]:
        if len(set(names)) != len(names):
            raise BadJointState(f"duplicate joint names in name {list(names)}")
        missing = [n for n in self.joint_names if n not in names]
        if missing:
            raise BadJointState(f"name lacks the joints {missing}")
        index = [names.index(n) for n in self.joint_names]
        self._checked_names = (names, index)
        return index
