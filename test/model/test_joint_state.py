"""JointStateCheck: what it refuses, also after a good name list was seen (the checked names are reused)."""

import math

import numpy as np
import pytest

from tray_transport.model.joint_state import BadJointState, JointStateCheck

UR = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def test_a_state_is_mapped_to_the_robots_order_and_extra_joints_are_ignored():
    check = JointStateCheck(UR)
    names = ("gripper", *reversed(UR))
    q, qd = check.check(1, names, [9.0, 5, 4, 3, 2, 1, 0], [9.0, 50, 40, 30, 20, 10, 0])
    np.testing.assert_array_equal(q, [0, 1, 2, 3, 4, 5])
    np.testing.assert_array_equal(qd, [0, 10, 20, 30, 40, 50])
    q, qd = check.check(2, names, [9.0, 6, 5, 4, 3, 2, 1])  # the same names again; no velocities
    np.testing.assert_array_equal(q, [1, 2, 3, 4, 5, 6])
    assert qd is None


@pytest.mark.parametrize(
    "names, positions, velocities, reason",
    [
        ((*UR[:5], UR[0]), [0.0] * 6, (), "duplicate joint names"),
        (UR[:5], [0.0] * 5, (), "lacks the joints"),
        (UR, [0.0] * 5, (), "5 positions for 6 names"),
        (UR, [0.0] * 6, [0.0] * 3, "3 velocities for 6 names"),
        (UR, [0.0] * 5 + [math.nan], (), "non-finite"),
        (UR, [0.0] * 6, [0.0] * 5 + [math.inf], "non-finite"),
    ],
)
def test_bad_fields_are_refused_even_after_a_good_state(names, positions, velocities, reason):
    check = JointStateCheck(UR)
    check.check(1, UR, [0.0] * 6, [0.0] * 6)  # a good one first: its names are remembered
    with pytest.raises(BadJointState, match=reason):
        check.check(2, names, positions, velocities, arrival=0.1)
    check.check(3, UR, [0.0] * 6, [0.0] * 6, arrival=0.2)  # and a good one is still taken


def test_an_earlier_stamp_is_out_of_order_unless_the_publisher_was_silent():
    check = JointStateCheck(UR, restart_after=0.5)
    check.check(100, UR, [0.0] * 6, arrival=10.0)
    with pytest.raises(BadJointState, match="out of order"):
        check.check(50, UR, [0.0] * 6, arrival=10.1)
    check.check(50, UR, [0.0] * 6, arrival=11.0)  # after 0.9 s of silence: a restarted clock
