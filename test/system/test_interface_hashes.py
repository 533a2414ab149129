"""The stand-ins for control_msgs and tf2_msgs (msg_defs/) are upstream's interfaces, field for field.

The registry lacks control_msgs and tf2_msgs, so scripts/setup.sh builds our own definitions
of the interfaces tray_transport uses into the venv. A client built against the real packages
(ur_robot_driver, rviz, tf2_ros on a native install) interoperates only if every type has
upstream's RIHS01 type hash (ROS 2 Jazzy's rosidl_generator_type_description: field names,
types, array and string bounds, nested types, field order). The hash leaves out constants and
default values, so those are compared separately.

The constants below were computed by rosidl_generator_type_description 4.6.6 (the wheels' rosidl,
with the wheels' common_interfaces 5.3.6 as dependencies) from upstream's own files, unmodified:
  control_msgs: github.com/ros-controls/control_msgs, branch jazzy at
                f901df2662f22a39a06aa04a85a34602c47e3cc0 (release 5.8.0), control_msgs/;
  tf2_msgs:     github.com/ros2/geometry2, branch jazzy at
                646342c6164e837d69460e3d28e7a025396544f6 (tf2_msgs 0.36.4), tf2_msgs/;
each package configured with its upstream CMakeLists.txt and only its
<package>__rosidl_generator_type_description target built. The TFMessage hash is also the one
rosbags carries for ROS 2 Jazzy (checked below).
"""

import json
import os
import sys
import time
from pathlib import Path

import pytest
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from rclpy.action import ActionServer
from rosbags.typesys import Stores, get_typestore
from rosidl_parser.definition import Action, IdlLocator, Message
from rosidl_parser.parser import parse_idl_file
from tf2_msgs.msg import TFMessage

_FJT = "control_msgs/action/FollowJointTrajectory"
UPSTREAM_HASHES = {
    "control_msgs/msg/JointTolerance": "RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "control_msgs/msg/JointComponentTolerance": (
        "RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4"
    ),
    _FJT: "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    _FJT + "_Goal": "RIHS01_8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205",
    _FJT + "_Result": "RIHS01_8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220",
    _FJT + "_Feedback": "RIHS01_3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49",
    _FJT + "_FeedbackMessage": "RIHS01_80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71",
    _FJT + "_SendGoal": "RIHS01_b13789dddc325a7a962825c45e28c77d37237ec129dd0c34dc5994562938c57f",
    _FJT + "_SendGoal_Request": "RIHS01_179c93691f1f6d1d115881ff88c3917b7cc6eac2ba4bf56766cc7c4389e19ef1",
    _FJT + "_SendGoal_Response": "RIHS01_e6a48ba740ae254500129a877f0b071be8663a115da1a539b74599cc97921fbf",
    _FJT + "_SendGoal_Event": "RIHS01_906dd566308db02673c73c654f69bdd84738589629c1bc2841ddb49059ed1c6f",
    _FJT + "_GetResult": "RIHS01_e3ceb38e3e1867c8dc0f46014df26e90eb93422f27e9e97f936e07f94be4bc8b",
    _FJT + "_GetResult_Request": "RIHS01_ecf7ea8463d3beec7084bca75216d0b01b87b6e1e4e09679bb26093041efcbe9",
    _FJT + "_GetResult_Response": "RIHS01_08eefbaa146ce02ba45898d5e99160afd6c4c54a30d159aee0f2ca6035b1580f",
    _FJT + "_GetResult_Event": "RIHS01_43161a489e52daaa5bbc2fa74f73f1804d099574fcf8f819170807d75472662a",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
}

# Upstream's constants, by structure: (name, value). Upstream declares no default values.
UPSTREAM_CONSTANTS = {
    "control_msgs/msg/JointTolerance": [],
    "control_msgs/msg/JointComponentTolerance": [
        ("X_AXIS", 1),
        ("Y_AXIS", 2),
        ("Z_AXIS", 3),
        ("TRANSLATION", 4),
        ("ROTATION", 5),
    ],
    "control_msgs/action/FollowJointTrajectory_Goal": [],
    "control_msgs/action/FollowJointTrajectory_Result": [
        ("SUCCESSFUL", 0),
        ("INVALID_GOAL", -1),
        ("INVALID_JOINTS", -2),
        ("OLD_HEADER_TIMESTAMP", -3),
        ("PATH_TOLERANCE_VIOLATED", -4),
        ("GOAL_TOLERANCE_VIOLATED", -5),
    ],
    "control_msgs/action/FollowJointTrajectory_Feedback": [],
    "tf2_msgs/msg/TFMessage": [],
}

STAND_INS = ("control_msgs", "tf2_msgs")


def installed_share(package: str) -> Path:
    """share/<package> of the first prefix on AMENT_PREFIX_PATH (when set) or of the venv that has it."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [sys.prefix]
    for prefix in prefixes:
        if (Path(prefix) / "share" / package / "package.xml").exists():
            return Path(prefix) / "share" / package
    pytest.fail(f"{package} is not installed in {prefixes}: run scripts/setup.sh (it builds msg_defs/{package})")


def installed_hashes(package: str) -> dict[str, str]:
    """Every `package/...` type hash listed in the package's installed type descriptions (*.json)."""
    hashes = {}
    for path in installed_share(package).glob("*/*.json"):
        for entry in json.loads(path.read_text())["type_hashes"]:
            if entry["type_name"].startswith(package + "/"):
                assert hashes.setdefault(entry["type_name"], entry["hash_string"]) == entry["hash_string"]
    return hashes


@pytest.mark.parametrize("package", STAND_INS)
def test_every_installed_type_hashes_as_upstream(package):
    expected = {name: h for name, h in UPSTREAM_HASHES.items() if name.startswith(package + "/")}
    assert installed_hashes(package) == expected


@pytest.mark.parametrize("package", STAND_INS)
def test_constants_and_default_values_are_upstreams(package):
    share = installed_share(package)
    constants, defaults = {}, []
    for idl in sorted(share.glob("*/*.idl")):
        for element in parse_idl_file(IdlLocator(share, idl.relative_to(share))).content.elements:
            messages = (
                [element]
                if isinstance(element, Message)
                else ([element.goal, element.result, element.feedback] if isinstance(element, Action) else [])
            )
            for message in messages:
                name = "/".join(message.structure.namespaced_type.namespaced_name())
                constants[name] = [(c.name, c.value) for c in message.constants]
                defaults += [(name, m.name) for m in message.structure.members if m.has_annotation("default")]
    assert constants == {n: c for n, c in UPSTREAM_CONSTANTS.items() if n.startswith(package + "/")}
    assert defaults == []


def test_the_recorded_tfmessage_hash_is_the_one_rosbags_has_for_jazzy():
    """An independent source: rosbags' own copy of the ROS 2 Jazzy message definitions."""
    store = get_typestore(Stores.ROS2_JAZZY)
    assert store.hash_rihs01("tf2_msgs/msg/TFMessage") == UPSTREAM_HASHES["tf2_msgs/msg/TFMessage"]


def test_the_loaded_type_supports_announce_upstreams_hashes(ros_node):
    """The hash a native peer sees in discovery: the one rclpy's loaded C type support reports."""
    publishers = [
        ros_node.create_publisher(TFMessage, "hash_probe/tf", 1),
        ros_node.create_publisher(JointTolerance, "hash_probe/tolerance", 1),
    ]
    server = ActionServer(
        ros_node,
        FollowJointTrajectory,
        "hash_probe/follow_joint_trajectory",
        execute_callback=lambda goal: FollowJointTrajectory.Result(),
    )
    expected = {
        "/hash_probe/tf": UPSTREAM_HASHES["tf2_msgs/msg/TFMessage"],
        "/hash_probe/tolerance": UPSTREAM_HASHES["control_msgs/msg/JointTolerance"],
        "/hash_probe/follow_joint_trajectory/_action/feedback": UPSTREAM_HASHES[
            "control_msgs/action/FollowJointTrajectory_FeedbackMessage"
        ],
    }
    try:
        announced = {}
        deadline = time.monotonic() + 30
        while len(announced) < len(expected) and time.monotonic() < deadline:
            for topic in expected:
                infos = ros_node.get_publishers_info_by_topic(topic)
                if infos:
                    announced[topic] = str(infos[0].topic_type_hash)
            time.sleep(0.05)
        assert announced == expected
    finally:
        server.destroy()
        for publisher in publishers:
            ros_node.destroy_publisher(publisher)
