"""The arm's description and TF, as robot_state_publisher publishes them beside ur_robot_driver.

The mock driver stands in for both (`RobotStateBroadcaster`): the URDF on `robot_description`
(std_msgs/String) and the links joined by fixed joints on `tf_static`, both transient local and
published once; the links joined by the arm's joints on `tf`, at `rate` Hz from the last measured
joint state and stamped with it (robot_state_publisher's publish_frequency; 500 Hz of TF would
cost the driver's cycle more than a viewer gains). Frame names are ur_description's
(`base_link`, `base`, `tool0`, ...) plus `tray_base` and `tray`. Names are relative: a cell in a
namespace publishes /cell1/tf, which RViz and tf2 listeners read through a remap, as multi-robot
setups do.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from tray_transport.model.link_transforms import LinkTransforms
from tray_transport.ros.conversions import nanoseconds_to_time, transform_msg
from tray_transport.ros.qos import LATCHED

TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)  # tf2_ros's TransformBroadcaster's


class RobotStateBroadcaster:
    """Publishes `urdf` and the TF tree of `model` (built from it) for `node`; `on_state` hands it each joint state.

    Call on_state and let the timer run in one mutually exclusive callback group (the driver's control cycle).
    """

    def __init__(self, node: Node, urdf: str, model: pin.Model, rate: float, callback_group=None):
        self._tree = LinkTransforms(model)
        self._tf = node.create_publisher(TFMessage, "tf", TF_QOS)
        node.create_publisher(String, "robot_description", LATCHED).publish(String(data=urdf))
        static_stamp = node.get_clock().now().to_msg()
        static = TFMessage(transforms=[transform_msg(link, static_stamp) for link in self._tree.fixed()])
        node.create_publisher(TFMessage, "tf_static", LATCHED).publish(static)
        self._latest: tuple[int, np.ndarray] | None = None  # (stamp ns, joint positions rad) not yet published
        node.create_timer(1.0 / rate, self._publish, callback_group=callback_group)

    def on_state(self, stamp_ns: int, positions: np.ndarray) -> None:
        """The measured joint positions (rad, the model's joint order) stamped `stamp_ns`."""
        self._latest = (stamp_ns, positions)

    def _publish(self) -> None:
        if self._latest is None:  # no new state since the last publication
            return
        stamp_ns, positions = self._latest
        self._latest = None
        stamp = nanoseconds_to_time(stamp_ns)
        self._tf.publish(TFMessage(transforms=[transform_msg(link, stamp) for link in self._tree.moving(positions)]))
