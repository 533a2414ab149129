"""Every URDF link's pose in its parent link's frame, for TF: what robot_state_publisher computes.

The links joined by fixed joints (`base_link` -> `base`, `tool0` -> `tray_base` -> `tray`, ...) go
on /tf_static once; those joined by the six revolute joints go on /tf with each joint state.
Pinocchio's model of the URDF gives both: each link is a BODY frame whose parent frame is the
joint that carries it, and that joint's parent frame is the parent link. Poses are 4x4
homogeneous matrices, m and rad, child frame in parent frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike


@dataclasses.dataclass(frozen=True)
class LinkTransform:
    """The `child` link's frame in the `parent` link's frame (4x4 homogeneous, m)."""

    parent: str
    child: str
    matrix: np.ndarray


class LinkTransforms:
    """The parent-to-child transforms of a Pinocchio model built from a URDF (constant model, own scratch data)."""

    def __init__(self, model: pin.Model):
        self.model = model
        self.data = model.createData()
        self._fixed: list[tuple[int, int]] = []  # (parent link frame, child link frame)
        self._moving: list[tuple[int, int]] = []
        for child, frame in enumerate(model.frames):
            if frame.type != pin.FrameType.BODY:
                continue
            joint = model.frames[frame.parentFrame]
            parent = joint.parentFrame
            if parent == frame.parentFrame or model.frames[parent].type != pin.FrameType.BODY:
                continue  # the root link (its parent is the universe)
            pair = (parent, child)
            (self._fixed if joint.type == pin.FrameType.FIXED_JOINT else self._moving).append(pair)
        self._fixed_transforms = self._transforms(self._fixed, pin.neutral(model))

    def fixed(self) -> list[LinkTransform]:
        """The links joined by fixed joints: the same for every joint state (/tf_static)."""
        return list(self._fixed_transforms)

    def moving(self, q: ArrayLike) -> list[LinkTransform]:
        """The links joined by the arm's joints at joint positions `q` (rad, the model's joint order)."""
        return self._transforms(self._moving, np.asarray(q, dtype=float))

    def _transforms(self, pairs: list[tuple[int, int]], q: np.ndarray) -> list[LinkTransform]:
        pin.framesForwardKinematics(self.model, self.data, q)
        frames, placements = self.model.frames, self.data.oMf
        return [
            LinkTransform(frames[p].name, frames[c].name, (placements[p].actInv(placements[c])).homogeneous.copy())
            for p, c in pairs
        ]
