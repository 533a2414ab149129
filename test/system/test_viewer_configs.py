"""The RViz config and the Foxglove layout name only topics the cell publishes (granted to a
publisher by the SROS2 policy, security/policy.xml) and only the namespaces tray_transport.ros.markers
draws, and the fixed frame is one the driver's TF tree has."""

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from tray_transport.model.robot import TrayRobot
from tray_transport.ros.markers import OBJECTS_NS, SLIP_ONSETS_NS, TRAY_PATH_NS

REPO = Path(__file__).resolve().parents[2]
VIEWERS = REPO / "config" / "viewers"


def published_topics() -> set[str]:
    root = ET.parse(REPO / "security" / "policy.xml").getroot()
    return {t.text for topics in root.iter("topics") if topics.get("publish") == "ALLOW" for t in topics.iter("topic")}


def test_the_rviz_config_reads_published_topics_in_a_known_frame():
    config = yaml.safe_load((VIEWERS / "tray_transport.rviz").read_text())
    manager = config["Visualization Manager"]
    displays = {d["Class"]: d for d in manager["Displays"]}
    topics = {displays["rviz_default_plugins/RobotModel"]["Description Topic"]["Value"]}
    markers = displays["rviz_default_plugins/MarkerArray"]
    topics.add(markers["Topic"]["Value"])
    assert topics == {"/robot_description", "/markers"} and topics <= published_topics()
    assert set(markers["Namespaces"]) == {OBJECTS_NS, TRAY_PATH_NS, SLIP_ONSETS_NS}
    assert markers["Topic"]["Durability Policy"] == "Transient Local"  # the markers are latched
    frames = {frame.name for frame in TrayRobot().model.frames}
    assert manager["Global Options"]["Fixed Frame"] in frames


def test_the_foxglove_layout_reads_published_topics():
    layout = json.loads((VIEWERS / "tray_transport.foxglove.json").read_text())
    text = json.dumps(layout["configById"])
    named = set(re.findall(r'"(/[a-z_/]+?)(?:\.[a-z_\[\]0-9]+)?"', text))
    assert {"/markers", "/robot_description", "/joint_states", "/slip_events"} <= named
    assert named <= published_topics(), named - published_topics()
