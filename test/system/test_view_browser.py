"""`tray-transport view` in a real browser (Debian's Chromium, headless, software WebGL), on the simulated
workcell: what a person would see. The page's URL is the command's first line; between a screenshot at
rest and one after a fast motion the arm has moved and the spectrogram and the friction margin plot have
changed; the slide that motion makes, heard, is on the page (a red line on the spectrogram, a line of
text). The screenshot after the slide is kept as docs/images/view.png with TRAY_TRANSPORT_KEEP_SCREENSHOTS.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from tray_transport_interfaces.msg import SlipEvent, TrayObjects
from tray_transport_interfaces.srv import SetObjects

from helpers.browser import page_text_with, screenshot
from helpers.ros import NodeProcess
from ros.test_mock_workcell_node import call, cube_msg
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.planning import TransportPlanner, TransportProblem
from tray_transport.ros.driver_client import DriverClient, wait_until
from tray_transport.ros.qos import LATCHED, slip_events_publisher_qos

REPO = Path(__file__).resolve().parents[2]
PORT = 8791
URL = f"http://127.0.0.1:{PORT}"
PANEL_X = (
    1050  # the page's control panel (spectrogram, plots) is right of this column at helpers.browser's WINDOW width
)


def red_pixels(image: np.ndarray) -> int:
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 190) & (g < 90) & (b < 90)))


@pytest.fixture(scope="module")
def cell(ros_node, tmp_path_factory):
    driver = NodeProcess.module(
        "tray_transport.ros.mock_ur5e_driver_node", "--ros-args", "-p", "reject_friction_violations:=false"
    )
    driver.wait_for_line("simulated workcell on", timeout=60)
    view = NodeProcess.module(
        "tray_transport.apps.cli", "view", "--port", str(PORT), "--audio-topic", "mock/contact_mic"
    )
    view.wait_for_line("view up", timeout=60)
    yield ros_node, driver, view, tmp_path_factory.mktemp("screens")
    assert view.stop() == 0
    assert driver.stop() == 0


def test_the_first_line_is_the_url(cell):
    _, _, view, _ = cell
    assert view.lines[0] == URL


def test_the_arm_moves_the_spectrogram_updates_and_a_heard_slide_shows(cell):
    node, _, _, screens = cell
    robot = TrayRobot()
    client = DriverClient(node)
    q_start = client.wait_for_joint_state(timeout=60)
    at_rest = screenshot(URL, screens / "view_rest.png")

    cube = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21)
    assert call(node, SetObjects, "/mock/set_objects", SetObjects.Request(objects=[cube_msg()])).success
    node.create_publisher(TrayObjects, "/tray_objects", LATCHED).publish(TrayObjects(objects=[cube_msg()]))
    # The slip detector's part, as it would hear it: each of the mock's onsets on /slip_events at once
    # (a calibrated detector takes minutes to set up).
    events = node.create_publisher(SlipEvent, "/slip_events", slip_events_publisher_qos())
    heard = []

    def hear(onset: SlipEvent) -> None:
        heard.append(onset)
        events.publish(onset)

    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(SlipEvent, "/mock/slip_onsets", hear, reliable)
    time.sleep(1.0)  # the view matches /slip_events
    # An unconstrained plan (no friction model): fast enough to slide the cube, as a too-fast plan would.
    q_goal = robot.ik_tray_nearest(level_tray_pose((0.15, 0.80, 0.20)), seed=q_start)
    out = TransportPlanner(robot).plan(TransportProblem(q_start, q_goal, [cube], None))
    start_ns = client.send(out.trajectory(robot.joint_names), start_in=0.3)
    wait_until(node, start_ns + int((out.duration + 0.3) * 1e9))
    assert heard, "the cube did not slide"
    moved = screenshot(URL, screens / "view_slide.png")

    scene_change = np.abs(at_rest[:, :PANEL_X].astype(int) - moved[:, :PANEL_X].astype(int)).sum(axis=2)
    assert np.count_nonzero(scene_change > 60) > 500, "the arm is drawn where it was before the motion"
    panel_change = np.abs(at_rest[:, PANEL_X:].astype(int) - moved[:, PANEL_X:].astype(int)).sum(axis=2)
    assert np.count_nonzero(panel_change > 60) > 2000, "the spectrogram and the margin plot did not change"
    # In the panel red is the slips' colour alone (in 3-D the base frame's x axis is red too).
    assert red_pixels(at_rest[:, PANEL_X:]) == 0
    assert red_pixels(moved[:, PANEL_X:]) > 50, "no heard onset on the spectrogram"
    text = page_text_with(URL, "into the motion")
    assert "cube</strong> slid" in text and "into the motion" in text, "the heard slide is not listed"
    if os.environ.get("TRAY_TRANSPORT_KEEP_SCREENSHOTS"):
        shutil.copy(screens / "view_slide.png", REPO / "docs" / "images" / "view.png")
