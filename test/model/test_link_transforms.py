"""The TF tree of the URDF: composed link by link, it must give UR's DH pose and the tray's mount offset."""

import numpy as np

from model.test_description import dh_reference
from tray_transport.model.description import UR_LINK_NAMES
from tray_transport.model.link_transforms import LinkTransforms
from tray_transport.model.robot import TrayRobot

RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])  # ur_description: `base` is `base_link` turned by pi about z


def pose_in(transforms, root: str, link: str) -> np.ndarray:
    """`link`'s pose in `root`, composed along the tree's parent links."""
    by_child = {t.child: t for t in transforms}
    pose = np.eye(4)
    while link != root:
        step = by_child[link]
        pose, link = step.matrix @ pose, step.parent
    return pose


def test_every_link_but_the_root_has_one_parent_and_the_arm_joints_are_the_moving_ones():
    tree = LinkTransforms(TrayRobot().model)
    fixed, moving = tree.fixed(), tree.moving(np.zeros(6))
    children = [t.child for t in fixed + moving]
    assert len(children) == len(set(children)) and "base_link" not in children
    assert {"base", "tool0", "tray_base", "tray", "flange"} <= {t.child for t in fixed}
    assert tuple(t.child for t in moving) == UR_LINK_NAMES


def test_the_composed_tree_is_the_dh_pose_of_tool0_and_the_tray_on_its_mount():
    robot = TrayRobot()
    tree = LinkTransforms(robot.model)
    dh, tray = robot.config.dh, robot.config.tray
    mount = np.eye(4)
    mount[2, 3] = tray.mount_offset + tray.thickness
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(robot.lower, robot.upper)
        transforms = tree.fixed() + tree.moving(q)
        np.testing.assert_allclose(pose_in(transforms, "base_link", "base"), RZ_PI, atol=1e-12)
        tool0_in_base = RZ_PI @ pose_in(transforms, "base_link", "tool0")
        np.testing.assert_allclose(tool0_in_base, dh_reference(dh.a, dh.d, dh.alpha, q), atol=1e-9)
        np.testing.assert_allclose(pose_in(transforms, "tool0", "tray"), mount, atol=1e-12)
