"""The generated URDF against UR's DH table, and against a UR model written elsewhere."""

import sysconfig
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from tray_transport.model import ur_ik
from tray_transport.model.description import RobotConfig, urdf_xml
from tray_transport.model.robot import TrayRobot
from tray_transport.resources import DEFAULT_URDF

DATA = Path(__file__).resolve().parent
EXAMPLE_ROBOT_DATA = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"


def dh_reference(a, d, alpha, q):
    """UR's DH product written out independently of the package: prod Rz Tz Tx Rx."""
    pose = np.eye(4)
    for ai, di, alphai, qi in zip(a, d, alpha, q):
        rz = np.array([[np.cos(qi), -np.sin(qi), 0, 0], [np.sin(qi), np.cos(qi), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        tz = np.eye(4)
        tz[2, 3] = di
        tx = np.eye(4)
        tx[0, 3] = ai
        rx = np.array(
            [
                [1, 0, 0, 0],
                [0, np.cos(alphai), -np.sin(alphai), 0],
                [0, np.sin(alphai), np.cos(alphai), 0],
                [0, 0, 0, 1],
            ]
        )
        pose = pose @ rz @ tz @ tx @ rx
    return pose


def test_tool0_matches_ur_dh_table_on_random_configurations():
    robot = TrayRobot()
    dh = robot.config.dh
    rng = np.random.default_rng(7)
    for _ in range(500):
        q = rng.uniform(robot.lower, robot.upper)
        np.testing.assert_allclose(
            robot.tool0_pose(q, "base"), dh_reference(dh.a, dh.d, dh.alpha, q), atol=1e-9, rtol=0
        )


def test_base_and_base_link_differ_by_pi_about_z():
    robot = TrayRobot()
    q = np.random.default_rng(1).uniform(-3, 3, 6)
    rz_pi = np.diag([-1.0, -1.0, 1.0, 1.0])
    np.testing.assert_allclose(robot.tool0_pose(q, "base_link"), rz_pi @ robot.tool0_pose(q, "base"), atol=1e-12)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    base_in_base_link = robot.data.oMf[robot.base_frame].homogeneous
    np.testing.assert_allclose(base_in_base_link, rz_pi, atol=1e-12)


def test_tray_frame_sits_on_tool0_at_the_configured_offset():
    robot = TrayRobot()
    tray = robot.config.tray
    q = np.random.default_rng(2).uniform(-3, 3, 6)
    offset = np.linalg.inv(robot.tool0_pose(q)) @ robot.tray_pose(q)
    expected = np.eye(4)
    expected[2, 3] = tray.mount_offset + tray.thickness
    np.testing.assert_allclose(offset, expected, atol=1e-12)


def test_committed_urdf_is_generated_from_the_config():
    assert DEFAULT_URDF.read_text() == urdf_xml(RobotConfig.load()), "run `tray-transport urdf` to regenerate"


@pytest.mark.skipif(
    not (EXAMPLE_ROBOT_DATA / "ur_description/urdf/ur5_robot.urdf").exists(), reason="example-robot-data missing"
)
def test_ur5_of_example_robot_data_agrees_with_this_code_on_ur5_dh():
    reference = pin.buildModelFromUrdf(str(EXAMPLE_ROBOT_DATA / "ur_description/urdf/ur5_robot.urdf"))
    reference_data = reference.createData()
    ours = TrayRobot.from_config_file(DATA / "ur5.yaml")
    rng = np.random.default_rng(3)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        pin.framesForwardKinematics(reference, reference_data, q)
        tool0 = (
            reference_data.oMf[reference.getFrameId("base")].inverse()
            * reference_data.oMf[reference.getFrameId("tool0")]
        )
        # example-robot-data writes pi with 13 digits, hence 1e-10 rather than 1e-12.
        np.testing.assert_allclose(ours.tool0_pose(q, "base"), tool0.homogeneous, atol=1e-10)
        np.testing.assert_allclose(ur_ik.forward(ours.config.dh, q), tool0.homogeneous, atol=1e-10)
        for solution in ours.ik_tool0(tool0.homogeneous, "base", seed=q):
            np.testing.assert_allclose(ours.tool0_pose(solution), tool0.homogeneous, atol=1e-9)


def test_drawn_links_join_joint_to_joint_at_any_pose(tmp_path):
    """The visuals RViz draws: each arm link's housing lies on its joint's axis, and its tubes run from
    its joint to the next one, so the drawn arm is connected wherever the joints are."""
    urdf = tmp_path / "ur5e_tray.urdf"
    urdf.write_text(urdf_xml(RobotConfig.load()))
    model, _, visual = pin.buildModelsFromUrdf(str(urdf))
    data, placements = model.createData(), pin.GeometryData(visual)
    links = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
    rng = np.random.default_rng(5)
    for q in rng.uniform(-np.pi, np.pi, (5, 6)):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, visual, placements)
        segments = {}
        for geometry, placement in zip(visual.geometryObjects, placements.oMg):
            half = placement.rotation[:, 2] * geometry.geometry.halfLength
            link = model.frames[geometry.parentFrame].name
            segments.setdefault(link, []).append((placement.translation - half, placement.translation + half))
        for index, link in enumerate(links):
            frame = data.oMi[model.getJointId(model.names[index + 1])]
            housing = [s for s in segments[link] if np.allclose((s[0] + s[1]) / 2, frame.translation, atol=1e-9)]
            assert housing, link
            axis = housing[0][1] - housing[0][0]
            assert abs(axis @ frame.rotation[:, 2]) == pytest.approx(np.linalg.norm(axis), abs=1e-9)
            after = None if index + 1 == len(links) else data.oMi[model.getJointId(model.names[index + 2])].translation
            if after is not None and np.linalg.norm(after - frame.translation) > 1e-9:  # else no tube to draw
                ends = [p for s in segments[link] for p in s]
                assert min(np.linalg.norm(p - after) for p in ends) < 1e-9, link
                assert min(np.linalg.norm(p - frame.translation) for p in ends) < 1e-9, link
