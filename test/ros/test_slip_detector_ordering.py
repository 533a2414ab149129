"""slip_detector_node when callbacks of different topics run in another order than the data came.

The node is built in this process and its callbacks are called directly, with the simulator's
audio of one collection line: the detector is calibrated on object-free executions, then an
execution's whole audio is handed over before its trajectory (as happens when a burst of
audio is taken ahead of the trajectory's callback). It must still hear the slip where it
happened, and hear nothing in an object-free execution.
"""

import numpy as np
import pytest
import rclpy
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from tray_transport_interfaces.msg import AudioChunk

from tray_transport.data.collection import line_joint_trajectory, straight_line_profile
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_to_msg
from tray_transport.sim.tray_physics import VibrationModel
from tray_transport.sim.workcell import run_trial

LINE = ((0.20, 0.60, 0.20), (-0.30, 0.60, 0.20))
CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA")
FRAMES = 1024
EXECUTION_SPACING_NS = 10 * 10**9


class Feed:
    """Hands the node one execution at a time on a common clock and a gapless sample index."""

    def __init__(self, node, robot, q_start, trajectory):
        self.node, self.robot, self.q_start, self.trajectory = node, robot, q_start, trajectory
        self.start_ns, self.index = 10**12, 0

    def execution(self, objects, seed: int, audio_first: bool) -> float | None:
        """One execution; returns the simulator's first slip onset (s into the motion) or None."""
        trial = run_trial(self.robot, self.trajectory, self.q_start, objects, seed, vibration=VibrationModel())
        self.start_ns += EXECUTION_SPACING_NS
        state = JointState(name=list(self.robot.joint_names), position=[float(x) for x in self.q_start])
        state.header.stamp = nanoseconds_to_time(self.start_ns - 10**8)
        msg = trajectory_to_msg(self.trajectory)
        msg.header.stamp = nanoseconds_to_time(self.start_ns)
        chunks = []
        for first in range(0, len(trial.audio) - FRAMES + 1, FRAMES):
            chunk = AudioChunk(sample_rate=trial.sample_rate, channels=1, first_sample_index=self.index)
            seconds = trial.audio_start + first / trial.sample_rate
            chunk.header.stamp = nanoseconds_to_time(self.start_ns + int(round(seconds * 1e9)))
            chunk.data = (trial.audio[first : first + FRAMES].astype(np.float32) / 32768.0).tolist()
            chunks.append(chunk)
            self.index += FRAMES
        self.node._on_joint_state(state)
        if not audio_first:
            self.node._on_trajectory(msg)
        for chunk in chunks:
            self.node._on_audio(chunk)
        if audio_first:
            self.node._on_trajectory(msg)
        # The next chunk, well past the motion, finishes the execution.
        self.index += int(trial.sample_rate * (EXECUTION_SPACING_NS * 1e-9 / 2))
        closing = AudioChunk(sample_rate=trial.sample_rate, channels=1, first_sample_index=self.index)
        closing.header.stamp = nanoseconds_to_time(self.start_ns + EXECUTION_SPACING_NS // 2)
        closing.data = [0.0] * FRAMES
        self.node._on_audio(closing)
        self.index += FRAMES
        onsets = trial.truth[0].slip_onsets if objects else []
        return onsets[0] if onsets else None


@pytest.fixture(scope="module")
def detector(tmp_path_factory):
    from tray_transport.ros.slip_detector_node import SlipDetectorNode

    rclpy.init(args=["--ros-args", "-p", f"data_dir:={tmp_path_factory.mktemp('noise')}", "-p", "mu_s:=0.21"])
    node = SlipDetectorNode()
    events = []
    node._event_pub.publish = events.append
    yield node, events
    node.destroy_node()
    rclpy.try_shutdown()


def test_audio_taken_before_its_trajectory_is_still_heard(detector):
    node, events = detector
    robot = TrayRobot()
    q_start = robot.ik_tray_nearest(level_tray_pose(LINE[0]), seed=[1.46, -2.49, -1.75, -0.48, -1.57, -3.03])
    trajectory = line_joint_trajectory(robot, straight_line_profile(*LINE, 2.5, 10.0), q_start)
    feed = Feed(node, robot, q_start, trajectory)

    assert node._on_calibrate(SetBool.Request(data=True), SetBool.Response()).success
    for seed in range(5):
        feed.execution([], seed, audio_first=False)
    assert node._on_calibrate(SetBool.Request(data=False), SetBool.Response()).success
    assert not events

    feed.execution([], 10, audio_first=True)
    assert not events, "an object-free execution was heard"
    onset = feed.execution([CUBE], 11, audio_first=True)
    assert onset is not None, "the cube should slide on this line"
    assert len(events) == 1, "the slip was not heard"
    heard = (events[0].onset_time.sec * 10**9 + events[0].onset_time.nanosec - feed.start_ns) * 1e-9
    assert heard == pytest.approx(onset, abs=0.005)
    assert events[0].speed > 0.1 and events[0].alpha > 0.0
