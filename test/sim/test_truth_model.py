"""The oracle: alpha_true(v) of the mock's vibration against its closed form, and the tray physics."""

import numpy as np
import pytest

from tray_transport.model.objects import TransportedObject
from tray_transport.physics.friction import MAX_CURVE_POINTS, SIM_TRUTH_NAME, FrictionModel, SampledFrictionScale
from tray_transport.physics.tray_motion import TrayMotionSample
from tray_transport.sim.tray_physics import TrayPhysics, VibrationModel
from tray_transport.sim.truth_model import TrueFrictionScale, sim_truth_curve, sim_truth_model

MOCK = VibrationModel(normal_gain=0.35, exponent=1.5)  # config/mock_ur5e_driver.yaml
G = 9.81


def test_the_law_is_one_minus_the_normal_amplitude_over_g():
    speeds = np.linspace(0.0, 1.8, 50)
    alpha, slope = TrueFrictionScale(MOCK)(speeds)
    np.testing.assert_allclose(alpha, 1.0 - 0.35 * speeds**1.5, atol=1e-12)
    np.testing.assert_allclose(alpha, MOCK.alpha_true(speeds, 0.2), atol=1e-12)
    np.testing.assert_allclose(slope, -0.35 * 1.5 * speeds**0.5, atol=1e-12)


def test_tangential_vibration_enters_through_mu_s():
    vibration = VibrationModel(normal_gain=0.2, tangential_gain=0.05, exponent=2.0)
    alpha, _ = TrueFrictionScale(vibration, mu_s=0.25)(1.2)
    assert alpha == pytest.approx(1.0 - (0.2 + 0.05 / 0.25) * 1.2**2)


def test_floored_c1_and_non_increasing():
    speeds = np.linspace(0.0, 3.0, 30001)
    alpha, slope = TrueFrictionScale(MOCK, floor=0.02)(speeds)
    assert alpha.min() == pytest.approx(0.02) and alpha.max() == 1.0
    assert np.all(np.diff(alpha) <= 1e-12)
    numeric = np.gradient(alpha, speeds)
    assert np.max(np.abs(numeric[1:-1] - slope[1:-1])) < 2e-3  # the slope is alpha's derivative: C^1
    v_floor = (0.98 / 0.35) ** (1 / 1.5)
    assert np.all(alpha[speeds > v_floor + 0.05] == 0.02)


def test_the_published_curve_is_the_law_through_the_planners_interpolation():
    speeds, alphas = sim_truth_curve(MOCK)
    assert len(speeds) <= MAX_CURVE_POINTS and speeds[0] == 0.0
    scale = SampledFrictionScale(speeds, alphas)  # what the planner builds from the message
    grid = np.linspace(0.0, 2.5, 2001)
    np.testing.assert_allclose(scale(grid)[0], TrueFrictionScale(MOCK)(grid)[0], atol=1e-5)


def test_a_flat_law_is_published_as_one():
    speeds, alphas = sim_truth_curve(VibrationModel(normal_gain=0.0))
    assert speeds[-1] == pytest.approx(4.0) and np.all(alphas == 1.0)


def test_the_model_is_named_sim_truth():
    model = sim_truth_model(MOCK)
    assert isinstance(model, FrictionModel) and model.name == SIM_TRUTH_NAME == "sim_truth"
    assert model.alpha(np.array([1.0]))[0][0] == pytest.approx(0.65)


def physics_threshold(vibration: VibrationModel, speed: float, seed: int, mu_s: float = 0.2, ramp: float = 0.5):
    """The demand ratio ||t|| / (mu_s g) at which an object on the level tray first slides, the tray moving
    at `speed` m/s while its tangential acceleration grows at ramp * mu_s g per second."""
    obj = TransportedObject("probe", (0.0, 0.0, 0.0), mu_s, 0.1)
    rate = 2000.0
    physics = TrayPhysics([obj], 0.15, vibration.with_random_phases(seed), 0.8, rate)
    velocity, zero = np.array([speed, 0.0, 0.0]), np.zeros(3)
    for k in range(int(3.0 / ramp * rate)):
        t = k / rate
        physics.step(TrayMotionSample(np.eye(3), velocity, np.array([ramp * mu_s * G * t, 0.0, 0.0]), zero, zero), t)
        if physics.slip_onsets[0]:
            return ramp * physics.slip_onsets[0][0]
    return np.inf


@pytest.mark.parametrize("speed", [0.3, 0.9, 1.5])
def test_the_tray_physics_slides_at_the_law(speed):
    """A level tray: the object breaks loose at alpha_true (within the ramp's rise over one 43 Hz period)."""
    law = float(TrueFrictionScale(MOCK)(speed)[0])
    measured = [physics_threshold(MOCK, speed, seed) for seed in range(2)]
    assert all(law - 1e-6 <= m <= law + 0.012 for m in measured), (law, measured)
