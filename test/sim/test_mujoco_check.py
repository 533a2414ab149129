"""The tray physics against MuJoCo on the same tray motions: below, near and above the limit."""

import pytest

from tray_transport.physics.friction import STANDARD_GRAVITY as G
from tray_transport.sim.mujoco_check import mujoco_slide, tray_physics_slide

pytest.importorskip("mujoco")


@pytest.mark.parametrize("mu", [0.21, 0.30])
def test_below_the_limit_neither_moves_more_than_a_tenth_of_a_millimetre(mu):
    acceleration = 0.8 * mu * G
    assert mujoco_slide(mu, acceleration, 0.25) < 0.1
    assert tray_physics_slide(mu, acceleration, 0.25) < 1e-6


@pytest.mark.parametrize("factor", [1.05, 1.5, 2.0])
@pytest.mark.parametrize("mu", [0.21, 0.30])
def test_above_the_limit_they_agree_within_ten_percent(mu, factor):
    acceleration = factor * mu * G
    ours, theirs = tray_physics_slide(mu, acceleration, 0.25), mujoco_slide(mu, acceleration, 0.25)
    assert ours > 1.0
    assert ours == pytest.approx(theirs, rel=0.10)
