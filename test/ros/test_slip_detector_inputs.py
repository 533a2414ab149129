"""slip_detector_node given any trajectory, and audio in huge chunks (issue #14), its callbacks called in this process.

Every trajectory either is listened to or is ignored with a warning, and the node goes on;
the audio it keeps for late executions is bounded in seconds whatever the chunk size.
"""

import array
import math
import tracemalloc

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Duration
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from tray_transport_interfaces.msg import AudioChunk

from tray_transport.model.description import PAPER_START_POSITIONS, UR_JOINT_NAMES
from tray_transport.model.trajectory import minimum_jerk
from tray_transport.ros.conversions import nanoseconds_to_time, trajectory_to_msg

FS = 44100
START = np.asarray(PAPER_START_POSITIONS, dtype=float)


@pytest.fixture(scope="module")
def detector(tmp_path_factory):
    from tray_transport.ros.slip_detector_node import SlipDetectorNode

    rclpy.init(args=["--ros-args", "-p", f"data_dir:={tmp_path_factory.mktemp('noise')}"])
    node = SlipDetectorNode()
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


class Clock:
    """Joint states stamped on a clock of their own, always fresh when a trajectory comes."""

    def __init__(self):
        self.stamp_ns = 10**12

    def joint_state(self, node) -> None:
        self.stamp_ns += 2 * 10**6
        state = JointState(name=list(UR_JOINT_NAMES), position=START.tolist())
        state.header.stamp = nanoseconds_to_time(self.stamp_ns)
        node._on_joint_state(state)


CLOCK = Clock()


def point(seconds: float, positions, velocities=()) -> JointTrajectoryPoint:
    sec = math.floor(seconds)
    return JointTrajectoryPoint(
        positions=[float(p) for p in positions],
        velocities=[float(v) for v in velocities],
        time_from_start=Duration(sec=sec, nanosec=int(round((seconds - sec) * 1e9))),
    )


def trajectory(*points, names=UR_JOINT_NAMES) -> JointTrajectory:
    return JointTrajectory(joint_names=list(names), points=list(points))


def good_move(duration=0.5, goal_offset=0.2, velocities=True) -> JointTrajectory:
    msg = trajectory_to_msg(minimum_jerk(UR_JOINT_NAMES, START, START + goal_offset, duration, 10))
    if not velocities:
        for p in msg.points:
            p.velocities, p.accelerations = [], []
    return msg


def handled(node, msg) -> tuple[int, int]:
    """(listened to, ignored) by the node for `msg`, given a fresh joint state just before."""
    before = (node._counts["trajectories"], node._counts["trajectories_ignored"])
    CLOCK.joint_state(node)
    node._on_trajectory(msg)  # must not raise
    return node._counts["trajectories"] - before[0], node._counts["trajectories_ignored"] - before[1]


DEGENERATE = {
    "a single point at t = 0 (the issue)": trajectory(point(0.0, START)),
    "a single point at t = 0 elsewhere": trajectory(point(0.0, START + 0.1)),
    "two points at t = 0": trajectory(point(0.0, START), point(0.0, START)),
    "all points at t = 0, with velocities": trajectory(*[point(0.0, START, np.zeros(6))] * 3),
    "a point at 1 ns": trajectory(point(1e-9, START)),
    "a point at 1 ms": trajectory(point(1e-3, START)),
    "a 601 s trajectory": trajectory(point(601.0, START)),
    "a 100 s trajectory (past max_execution_s)": trajectory(point(100.0, START + 0.1)),
    "NaN positions": trajectory(point(0.5, [math.nan] * 6)),
    "infinite positions": trajectory(point(0.5, [math.inf] * 6)),
    "huge positions": trajectory(point(0.5, [1e300] * 6)),
    "past the joint limits": trajectory(point(5.0, START + 7.0)),
    "too fast for the arm": trajectory(point(0.0, START), point(0.01, START + 1.0)),
    "NaN velocities": trajectory(point(0.5, START, [math.nan] * 6)),
    "moving at the end": trajectory(point(0.5, START, [0.1] * 6)),
    "no points": trajectory(),
    "unknown joints": trajectory(point(0.5, START), names=[f"j{i}" for i in range(6)]),
    "a missing joint": trajectory(point(0.5, START[:5]), names=UR_JOINT_NAMES[:5]),
    "ragged points": trajectory(point(0.5, START[:3])),
}


@pytest.mark.parametrize("case", list(DEGENERATE))
def test_a_trajectory_with_nothing_to_hear_is_ignored_and_the_next_is_listened_to(detector, case):
    assert handled(detector, DEGENERATE[case]) == (0, 1), case
    assert handled(detector, good_move()) == (1, 0)
    run = detector._runs[-1]
    assert len(run.bin_times) == 250 and 0.0 < run.until < 0.5


def test_a_trajectory_without_velocities_is_listened_to_with_its_peak_speed_inside(detector):
    assert handled(detector, good_move(velocities=False)) == (1, 0)
    run = detector._runs[-1]
    assert len(run.bin_times) == 250 and 0.0 <= run.until < 0.5


TIMES = st.sampled_from([0.0, 0.0, 1e-9, 0.001, 0.25, 0.5, 1.0, 100.0, 601.0])
OFFSETS = st.sampled_from([0.0, 0.1, -0.1, 7.0, math.nan, math.inf, 1e300])
VELOCITIES = st.sampled_from(["none", "zeros", "some", "nan", "short"])


@st.composite
def any_trajectory(draw) -> JointTrajectory:
    names = draw(
        st.sampled_from(
            [
                list(UR_JOINT_NAMES),
                list(reversed(UR_JOINT_NAMES)),
                list(UR_JOINT_NAMES[:5]),
                list(UR_JOINT_NAMES[:5]) + [UR_JOINT_NAMES[0]],
            ]
        )
    )
    points = []
    for _ in range(draw(st.integers(0, 4))):
        positions = [p + draw(OFFSETS) for p in START[: len(names)]]
        kind = draw(VELOCITIES)
        n = len(names)
        velocities = {"none": [], "zeros": [0.0] * n, "some": [0.3] * n, "nan": [math.nan] * n, "short": [0.0]}[kind]
        points.append(point(draw(TIMES), positions, velocities))
    return trajectory(*points, names=names)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(msg=any_trajectory())
def test_any_trajectory_is_listened_to_or_ignored_and_the_detector_goes_on(detector, msg):
    listened, ignored = handled(detector, msg)
    assert listened + ignored == 1
    if listened:
        run = detector._runs[-1]
        duration = run.trajectory.duration
        bins = run.bin_times
        assert 0.002 <= duration <= 30.0
        assert bins[0] == 0.0 and np.allclose(np.diff(bins), 0.002) and bins[-1] < duration <= bins[-1] + 0.002 + 1e-9
        assert run.until in bins


def test_kept_audio_of_huge_chunks_is_bounded_in_seconds_and_memory(detector):
    """The issue's case: 450 chunks of 10^5 samples (old: 400 of them kept, ~320 MB); 9 s kept now."""
    rng = np.random.default_rng(14)
    noise = array.array("f", rng.uniform(-1, 1, 10**5).astype(np.float32).tobytes())  # taken as is by the message
    stamp0, first0 = 5 * 10**12, 10**9  # later than anything above; a new capture for the node
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(450):
            msg = AudioChunk(sample_rate=FS, channels=1, first_sample_index=first0 + k * 10**5, data=noise)
            msg.header.stamp = nanoseconds_to_time(stamp0 + round(k * 10**5 / FS * 1e9))
            detector._on_audio(msg)
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    print(f"kept audio after 450 chunks of 10^5 samples: {grown / 2**20:.1f} MiB traced")
    assert grown < 9 * FS * 4 + 4 * 2**20, f"{grown / 2**20:.1f} MiB held"  # 9 s of float32, and slack
    assert detector._counts["audio_chunks"] >= 450
    assert detector.kept_audio_seconds() == pytest.approx(9.0)
