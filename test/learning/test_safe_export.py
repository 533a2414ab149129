"""The trainer's export: the model the planner loads is the safe alpha of the slips, not the MLP's own
extrapolation (issue #17: fitted on slips at 0.13-0.46 m/s, the MLP lies above a falling alpha_true
at transport speeds)."""

import numpy as np
import pytest

from tray_transport.learning.alpha_model import SafeCurve, check_fit, load_alpha, train_alpha
from tray_transport.learning.friction_intake import load_weights
from tray_transport.learning.safe_alpha import SafeAlphaSettings, TooFewOnsets, with_safe_alpha

TRANSPORT_SPEEDS = np.linspace(0.0, 1.6, 321)  # m/s: the demo's transports reach ~1.6


def law(speed):
    return np.clip(1.0 - 0.35 * np.asarray(speed) ** 1.5, 0.0, 1.0)  # the mock's alpha_true


@pytest.fixture(scope="module")
def glass():
    """69 slips of the glass at the collection lines' speeds, 0.01 of noise."""
    rng = np.random.default_rng(7)
    speeds = rng.uniform(0.13, 0.46, 69)
    alphas = law(speeds) + rng.normal(0.0, 0.01, 69)
    trained = train_alpha(speeds, alphas, "learned_glass", "glass", 0.17, epochs=600)
    return speeds, alphas, trained


def test_the_exported_model_is_the_safe_curve_below_the_truth_at_transport_speeds(glass):
    speeds, alphas, trained = glass
    safe, fit = with_safe_alpha(trained, speeds, alphas)
    exported = safe.exported()
    assert isinstance(exported, SafeCurve)
    alpha, slope = exported(TRANSPORT_SPEEDS)
    assert np.all(alpha <= law(TRANSPORT_SPEEDS) + 1e-9)  # never more friction than there is
    assert np.all(np.diff(alpha) <= 1e-12) and np.all(slope <= 1e-12)
    assert np.all((alpha > 0.0) & (alpha <= 1.0))
    # beyond the fastest slip it falls to its floor within the speed margin: a speed limit for the planner
    top = fit.speed_range[1]
    assert exported(np.array([top + SafeAlphaSettings().speed_margin + 0.02]))[0][0] == pytest.approx(0.05)
    # the MLP itself stays what it was: above the falling truth beyond its data
    assert np.max(trained.network()(TRANSPORT_SPEEDS)[0] - law(TRANSPORT_SPEEDS)) > 0.1
    check_fit(safe)


def test_the_saved_model_gives_the_planner_the_safe_curve(glass, tmp_path):
    speeds, alphas, trained = glass
    safe, _ = with_safe_alpha(trained, speeds, alphas)
    path = safe.save(tmp_path / "models" / "learned_glass_v1.pt")
    loaded = load_alpha(path)
    np.testing.assert_allclose(loaded.exported()(TRANSPORT_SPEEDS)[0], safe.exported()(TRANSPORT_SPEEDS)[0])
    planner_alpha = load_weights(str(path), tmp_path / "models")  # friction_intake: what planner_node takes
    np.testing.assert_allclose(planner_alpha(TRANSPORT_SPEEDS)[0], safe.exported()(TRANSPORT_SPEEDS)[0])
    speeds_published, alphas_published = planner_alpha.curve()
    assert speeds_published[0] == 0.0 and np.all(np.diff(alphas_published) <= 0.0)


def test_a_model_saved_without_a_safe_curve_still_loads_as_its_mlp(glass, tmp_path):
    _, _, trained = glass
    loaded = load_alpha(trained.save(tmp_path / "old_v1.pt"))
    assert loaded.safe_curve is None
    np.testing.assert_allclose(loaded.exported()(TRANSPORT_SPEEDS)[0], trained.network()(TRANSPORT_SPEEDS)[0])


def test_too_few_slips_are_refused(glass):
    speeds, alphas, trained = glass
    with pytest.raises(TooFewOnsets):
        with_safe_alpha(trained, speeds[:3], alphas[:3])
