"""The planner's alpha: monotone, below the evidence, conservative beyond it (issue #17's hidden laws)."""

import numpy as np
import pytest

from tray_transport.learning.safe_alpha import (
    POWER,
    SPEED_LIMIT,
    SafeAlphaSettings,
    TooFewOnsets,
    UnsafeModel,
    below_fraction,
    check_conservative,
    fit_safe_alpha,
    monotone_fit,
)


def constant(value: float):
    """alpha(v) = value at every speed (m/s), as a FrictionScale."""

    def scale(speed):
        speed = np.asarray(speed, dtype=float)
        return np.full(speed.shape, value), np.zeros(speed.shape)

    return scale


LAWS = [(0.35, 1.5), (0.2, 2.0), (0.5, 1.0), (0.15, 3.0), (0.0, 1.0)]


def samples(c, p, low, high, n, noise, outliers, seed):
    rng = np.random.default_rng(seed)
    v = rng.uniform(low, high, n)
    a = 1.0 - c * v**p + (rng.normal(0.0, noise, n) if noise else 0.0)
    a = np.where(rng.random(n) < outliers, rng.uniform(0.2, 1.0, n), a)
    return np.column_stack([v, a])


@pytest.mark.parametrize("c,p", LAWS)
@pytest.mark.parametrize("low,high", [(0.20, 0.31), (0.13, 0.46)])
@pytest.mark.parametrize("n,noise,outliers", [(20, 0.0, 0.0), (40, 0.01, 0.0), (85, 0.02, 0.1)])
def test_never_above_a_hidden_law_inside_or_beyond_the_trained_speeds(c, p, low, high, n, noise, outliers):
    evidence = samples(c, p, low, high, n, noise, outliers, seed=1)
    model = fit_safe_alpha(evidence, settings=SafeAlphaSettings(extrapolation=SPEED_LIMIT))
    speeds = np.linspace(0.0, 1.6, 400)
    truth = np.clip(1.0 - c * speeds**p, 0.0, 1.0)
    alpha, slope = model(speeds)
    assert np.all(alpha <= truth + 1e-9), float((alpha - truth).max())
    assert np.all(np.diff(alpha) <= 1e-12) and np.all(slope <= 1e-12)
    assert np.all((alpha > 0.0) & (alpha <= 1.0))
    inside = (speeds >= low) & (speeds <= high)
    assert np.sqrt(np.mean((alpha - truth)[inside] ** 2)) < (0.07 if outliers else 0.045)


def test_speed_limit_falls_to_the_floor_past_the_margin():
    evidence = samples(0.35, 1.5, 0.13, 0.46, 40, 0.01, 0.0, seed=2)
    settings = SafeAlphaSettings(extrapolation=SPEED_LIMIT, speed_margin=0.15, floor=0.05)
    model = fit_safe_alpha(evidence, settings=settings)
    top = evidence[:, 0].max()
    alpha = model(np.array([top + 0.16, 1.0, 3.0]))[0]
    np.testing.assert_allclose(alpha, 0.05)
    assert model(np.array([top]))[0][0] > 0.8


def test_power_extrapolation_keeps_falling_at_least_as_steeply_as_the_data():
    evidence = samples(0.35, 1.5, 0.13, 0.46, 60, 0.005, 0.0, seed=3)
    model = fit_safe_alpha(evidence, settings=SafeAlphaSettings(extrapolation=POWER))
    top = model.knots[-1]
    inside_slope = (model.conservative[-1] - model.conservative[-3]) / (model.knots[-1] - model.knots[-3])
    beyond = np.linspace(top + 0.05, 1.2, 20)
    slopes = np.diff(model(beyond)[0]) / np.diff(beyond)
    assert np.all(slopes <= inside_slope + 1e-6)


def test_flat_below_the_slowest_slip_not_one_at_rest():
    """A tilt-measured mu_s is high by up to one step: alpha = 1 near rest would slide at the start."""
    evidence = np.column_stack([np.linspace(0.3, 0.6, 20), np.full(20, 0.95)])
    model = fit_safe_alpha(evidence, settings=SafeAlphaSettings(margin=0.02))
    assert model(np.array([0.0]))[0][0] == pytest.approx(model(np.array([0.3]))[0][0])
    assert model(np.array([0.0]))[0][0] <= 0.95 - 0.02 + 1e-9


def test_held_bounds_raise_the_curve_but_never_above_the_central_fit():
    onsets = samples(0.35, 1.5, 0.13, 1.2, 60, 0.03, 0.0, seed=4)
    plain = fit_safe_alpha(onsets)
    speeds = np.linspace(0.0, 1.2, 200)
    truth = 1.0 - 0.35 * speeds**1.5
    held = np.column_stack([speeds[::10], truth[::10] - 0.005])  # grip proven just below the truth
    raised = fit_safe_alpha(onsets, held)
    a_plain, a_raised = plain(speeds)[0], raised(speeds)[0]
    assert np.all(a_raised >= a_plain - 1e-3) and np.mean(a_raised - a_plain) > 0.01  # PCHIP between knots
    assert np.all(raised.conservative <= raised.central + 1e-9)
    above = fit_safe_alpha(onsets, np.column_stack([speeds[::10], np.ones(20)]))  # claims of alpha 1 everywhere
    assert np.all(above.conservative <= above.central + 1e-9)


def test_beyond_the_fastest_slip_only_held_grip_counts():
    """Transports that held their grip faster than any heard slip move the speed limit on, at the grip
    they held, not at the central fit's extrapolation."""
    onsets = samples(0.35, 1.5, 0.13, 0.46, 40, 0.01, 0.0, seed=8)
    speeds = np.linspace(0.5, 1.0, 11)
    held = np.column_stack([speeds, 1.0 - 0.35 * speeds**1.5 - 0.1])  # grip held 0.1 below the truth
    settings = SafeAlphaSettings(extrapolation=SPEED_LIMIT, speed_margin=0.1)
    model = fit_safe_alpha(onsets, held, settings)
    assert model.speed_range[1] == pytest.approx(1.0, abs=0.02)  # the bound is read one curve step ahead
    grid = np.linspace(0.47, 1.0, 50)
    alpha = model(grid)[0]
    bound = np.array([held[held[:, 0] >= v, 1].max() for v in grid])
    assert np.all(alpha <= bound + 1e-9) and np.all(alpha >= bound - 0.06)
    assert model(np.array([1.11]))[0][0] == pytest.approx(settings.floor)


def test_onsets_heard_while_alpha_sweeps_fast_weigh_little():
    """An onset heard 8 ms off while the demand rises at 30 /s (a motion's first jerk) is 0.24 off."""
    good = samples(0.35, 1.5, 0.13, 1.2, 40, 0.01, 0.0, seed=9)
    rng = np.random.default_rng(9)
    v = rng.uniform(0.3, 1.0, 15)
    bad = np.column_stack([v, 1.0 - 0.35 * v**1.5 - 0.24, np.full(15, 0.22)])
    evidence = np.vstack([np.column_stack([good, np.full(len(good), 0.002)]), bad])
    weighted = fit_safe_alpha(evidence)
    unweighted = fit_safe_alpha(evidence[:, :2])
    speeds = np.linspace(0.3, 1.0, 50)
    truth = 1.0 - 0.35 * speeds**1.5
    assert np.sqrt(np.mean((weighted(speeds)[0] - truth) ** 2)) < 0.05
    assert np.mean(weighted(speeds)[0]) > np.mean(unweighted(speeds)[0]) + 0.02
    assert below_fraction(weighted, bad, tolerance=0.02) == 0.0  # they do not count against it either
    assert below_fraction(weighted, bad[:, :2], tolerance=0.02) == 1.0


def test_a_few_fast_slips_do_not_stretch_the_trained_range():
    """Two onsets far above the rest, heard high (excess over a steeply falling alpha), are not fitted
    as a trained range: the range ends where the onsets are dense, the curve falls to the floor past it."""
    dense = samples(0.35, 1.5, 0.13, 1.0, 60, 0.01, 0.0, seed=10)
    sparse = np.array([[1.55, 1.0 - 0.35 * 1.55**1.5 + 0.1], [1.6, 1.0 - 0.35 * 1.6**1.5 + 0.1]])
    model = fit_safe_alpha(np.vstack([dense, sparse]), settings=SafeAlphaSettings(min_support=3.0))
    assert model.knots[-1] < 1.3  # about a bandwidth past the dense onsets, not at the lone fast ones
    speeds = np.linspace(0.0, 1.7, 300)
    assert np.all(model(speeds)[0] <= 1.0 - 0.35 * speeds**1.5 + 1e-9)


def test_monotone_fit_is_non_increasing_and_robust():
    rng = np.random.default_rng(5)
    v = rng.uniform(0.0, 1.5, 200)
    a = 1.0 - 0.3 * v + rng.normal(0.0, 0.01, 200)
    a[:20] = 0.2  # a cluster of false alarms
    knots = np.linspace(0.0, 1.5, 16)
    values = monotone_fit(v, a, knots, smoothing=0.3, huber=0.02)
    assert np.all(np.diff(values) <= 1e-12)
    assert np.max(np.abs(values - (1.0 - 0.3 * knots))) < 0.05


def test_refusals():
    evidence = samples(0.35, 1.5, 0.13, 0.8, 40, 0.01, 0.0, seed=6)
    fitted = fit_safe_alpha(evidence)
    check_conservative(fitted, evidence)
    with pytest.raises(UnsafeModel, match="claims more friction"):
        check_conservative(constant(1.0), evidence)  # Coulomb's alpha against slips heard below it

    def rising(speed):
        speed = np.asarray(speed, float)
        return np.clip(0.5 + 0.1 * speed, 0.0, 1.0), np.full(speed.shape, 0.1)

    with pytest.raises(UnsafeModel, match="rises"):
        check_conservative(rising, [])
    with pytest.raises(TooFewOnsets):
        fit_safe_alpha(evidence[:3])
    with pytest.raises(ValueError):
        SafeAlphaSettings(extrapolation="hope")


def test_the_paper_mlp_lies_above_a_falling_law_beyond_its_data_and_the_safe_model_does_not():
    """The defect of issue #17 (ExportedAlpha continues linearly past the collection speeds)."""
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from tray_transport.learning.alpha_model import train_alpha

    evidence = samples(0.35, 1.5, 0.13, 0.46, 69, 0.01, 0.0, seed=7)
    mlp = train_alpha(evidence[:, 0], evidence[:, 1], "glass", "glass", 0.17, epochs=600).exported()
    safe = fit_safe_alpha(evidence)
    speeds = np.linspace(0.6, 1.6, 50)
    truth = 1.0 - 0.35 * speeds**1.5
    assert np.max(mlp(speeds)[0] - truth) > 0.1
    assert np.max(safe(speeds)[0] - truth) <= 0.0
