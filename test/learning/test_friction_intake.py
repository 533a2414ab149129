"""Friction models from outside: alpha in (0, 1], bounded curves, weights only from regular files
under the models directory, a bounded model table; and no model makes a plan faster than Coulomb."""

import math
import os
import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planning.test_planner import CUBE, check_executed_motion, endpoints, robot  # noqa: F401 (fixtures)
from tray_transport.learning.alpha_model import ExportedAlpha, train_alpha
from tray_transport.learning.friction_intake import (
    MAX_WEIGHTS_BYTES,
    FrictionModelTable,
    ModelRefused,
    check_alpha,
    load_weights,
    read_weights,
)
from tray_transport.physics.friction import MAX_CURVE_POINTS, FrictionModel, SampledFrictionScale
from tray_transport.planning import TransportPlanner, TransportProblem

SPEEDS = np.linspace(0.0, 1.5, 16)


def bounded_quadratic(speed):
    """alpha = 1 - 0.3 v^2, held at 0.2 from 1.63 m/s on."""
    raw = 1.0 - 0.3 * speed**2
    return np.maximum(raw, 0.2), np.where(raw > 0.2, -0.6 * speed, 0.0)


# Sampled curves -----------------------------------------------------------------------------------
@pytest.mark.parametrize("alpha", [5.0, 1e300, 1.0 + 1e-12, 0.0, -0.3])
def test_a_curve_with_an_alpha_outside_0_1_is_refused(alpha):
    alphas = np.full(len(SPEEDS), 0.8)
    alphas[7] = alpha
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        SampledFrictionScale(SPEEDS, alphas)


def test_a_curve_of_alpha_one_is_coulomb_and_is_taken():
    curve = SampledFrictionScale(SPEEDS, np.ones(len(SPEEDS)))
    values, slopes = curve(np.linspace(0.0, 3.0, 50))
    np.testing.assert_array_equal(values, 1.0)
    np.testing.assert_array_equal(slopes, 0.0)


def test_a_curve_longer_than_the_limit_is_refused_and_one_at_the_limit_taken():
    speeds = np.linspace(0.0, 2.0, MAX_CURVE_POINTS + 1)
    with pytest.raises(ValueError, match=f"at most {MAX_CURVE_POINTS}"):
        SampledFrictionScale(speeds, np.ones(len(speeds)))
    with pytest.raises(ValueError, match=f"at most {MAX_CURVE_POINTS}"):
        SampledFrictionScale(np.linspace(0.0, 2.0, 10**6), np.ones(10**6))
    SampledFrictionScale(speeds[:MAX_CURVE_POINTS], np.ones(MAX_CURVE_POINTS))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(alphas=st.lists(st.floats(1e-3, 1.0), min_size=2, max_size=12))
def test_a_taken_curve_stays_in_0_1_between_its_samples(alphas):
    """PCHIP does not overshoot: a curve whose samples are in (0, 1] is in (0, 1] everywhere."""
    speeds = np.cumsum(np.linspace(0.05, 0.3, len(alphas)))
    curve = SampledFrictionScale(speeds, alphas)
    values, _ = curve(np.linspace(0.0, speeds[-1] + 1.0, 5000))
    assert values.min() >= min(alphas) - 1e-12 and values.max() <= max(alphas) + 1e-12


# alpha of any model -------------------------------------------------------------------------------
def mlp(output_bias: float, slope_weight: float = 0.0) -> ExportedAlpha:
    """A one-hidden-unit network: alpha(v) = relu-ish(v) * slope_weight + output_bias (before clipping)."""
    layers = [(np.array([[1.0]]), np.array([0.0])), (np.array([[slope_weight]]), np.array([output_bias]))]
    return ExportedAlpha(layers, 1.0, (0.0, 1.0))


def test_alpha_of_a_trained_model_is_checked_on_the_speed_grid():
    check_alpha(mlp(0.8, -0.1))  # clipped to [0.1, 1] by ExportedAlpha: taken
    with pytest.raises(ModelRefused, match=r"in \(0, 1\]"):
        check_alpha(mlp(math.nan))
    with pytest.raises(ModelRefused, match=r"in \(0, 1\]"):
        check_alpha(lambda v: (np.where(v > 2.0, 5.0, 0.9), np.zeros_like(v)))  # only fast speeds break it
    with pytest.raises(ModelRefused, match="cannot be evaluated"):
        check_alpha(lambda v: 1 / 0)
    with pytest.raises(ModelRefused, match=r"in \(0, 1\] .* at 1.83 m/s"):
        check_alpha(lambda v: (1.0 - 0.3 * v**2, -0.6 * v))  # below 0 from 1.83 m/s


# Weights files --------------------------------------------------------------------------------------
@pytest.fixture
def models_dir(tmp_path):
    directory = tmp_path / "models"
    directory.mkdir()
    return directory


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    speeds = np.linspace(0.1, 0.9, 12)
    return train_alpha(speeds, 1.0 - 0.3 * speeds, name="net", material="PLA", mu_s=0.21, epochs=50)


def test_a_weights_file_under_the_models_directory_is_loaded_as_saved(models_dir, trained):
    path = trained.save(models_dir / "net_v1.pt")
    alpha = load_weights(str(path), models_dir)
    speeds = np.linspace(0.0, 3.0, 40)
    np.testing.assert_allclose(alpha(speeds)[0], trained.exported()(speeds)[0], rtol=0, atol=1e-12)


def test_files_outside_the_models_directory_are_refused(models_dir, trained, tmp_path):
    outside = trained.save(tmp_path / "net_v1.pt")
    (models_dir / "link.pt").symlink_to(outside)
    (models_dir / "zero.pt").symlink_to("/dev/zero")
    for path in (
        str(outside),
        "/etc/passwd",
        "/dev/zero",
        "/dev/urandom",
        str(models_dir / "link.pt"),
        str(models_dir / "zero.pt"),
        str(models_dir / ".." / "net_v1.pt"),
    ):
        with pytest.raises(ModelRefused, match="not a file under the models directory"):
            read_weights(path, models_dir)


def test_a_symlink_inside_the_models_directory_to_a_file_inside_it_is_followed(models_dir, trained):
    path = trained.save(models_dir / "net_v1.pt")
    (models_dir / "latest.pt").symlink_to(path.name)
    assert read_weights(str(models_dir / "latest.pt"), models_dir) == path.read_bytes()


@pytest.mark.parametrize("kind", ["fifo", "directory", "missing", "relative", "too big", "the directory itself"])
def test_what_is_not_a_small_regular_file_is_refused_without_blocking(models_dir, kind):
    path = models_dir / "model.pt"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "too big":
        with open(path, "wb") as file:
            file.truncate(MAX_WEIGHTS_BYTES + 1)  # sparse: no disk used
    elif kind == "relative":
        path = "models/model.pt"
    elif kind == "the directory itself":
        path = models_dir
    outcome = {}

    def read():
        try:
            read_weights(str(path), models_dir)
        except ModelRefused as error:
            outcome["refused"] = str(error)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout=30)
    if kind == "fifo" and reader.is_alive():
        with open(path, "wb"):  # unblock the reader before failing
            pass
    assert not reader.is_alive(), f"reading a {kind} blocked"
    assert "refused" in outcome, f"a {kind} was read"
    print(f"{kind}: {outcome['refused']}")


def test_a_corrupt_weights_file_is_refused_with_its_name(models_dir):
    path = models_dir / "bad.pt"
    path.write_bytes(b"not a model")
    with pytest.raises(ModelRefused, match="bad.pt"):
        load_weights(str(path), models_dir)


# The model table ----------------------------------------------------------------------------------
def curve_model(name: str, alpha: float = 0.8) -> FrictionModel:
    return FrictionModel.learned(name, SampledFrictionScale([0.0, 1.0], [1.0, alpha]))


def test_a_model_loaded_late_never_replaces_a_later_message():
    table = FrictionModelTable()
    assert table.offer(2, curve_model("pla", 0.7))  # message 2 (a curve) taken first
    assert not table.offer(1, curve_model("pla", 0.9))  # message 1 (weights) finished loading after it
    assert table.offer(3, curve_model("glass"))
    assert table.offer(1, curve_model("old"))  # another name, loaded late: kept, but not current
    models, current = table.snapshot()
    assert current == "glass" and models["pla"].alpha(1.0)[0] == pytest.approx(0.7) and "old" in models


def test_the_table_keeps_a_bounded_number_of_names_and_never_drops_the_current():
    table = FrictionModelTable(max_models=4)
    for sequence in range(1, 101):
        assert table.offer(sequence, curve_model(f"m{sequence % 7}"))
        models, current = table.snapshot()
        assert len(models) <= 4 and current == f"m{sequence % 7}" and current in models
    assert sorted(table.snapshot()[0]) == sorted(f"m{s % 7}" for s in range(97, 101))


# No model makes a plan faster than Coulomb -------------------------------------------------------
@pytest.fixture(scope="module")
def coulomb_duration(robot, endpoints):  # noqa: F811
    plan = TransportPlanner(robot).plan(TransportProblem(*endpoints, [CUBE], FrictionModel.coulomb()))
    assert plan.success, plan.message
    return plan.duration


@pytest.mark.parametrize("name", ["alpha one", "quadratic", "sampled", "trained"])
def test_a_learned_plan_is_never_faster_than_the_coulomb_plan(
    robot,  # noqa: F811
    endpoints,  # noqa: F811
    coulomb_duration,
    trained,
    name,
):
    alpha = {
        "alpha one": SampledFrictionScale(SPEEDS, np.ones(len(SPEEDS))),
        "quadratic": bounded_quadratic,
        "sampled": SampledFrictionScale(SPEEDS, 1.0 - 0.3 * SPEEDS**2 / 2.25),
        "trained": trained.exported(),
    }[name]
    check_alpha(alpha)
    model = FrictionModel.learned(name, alpha)
    planner = TransportPlanner(robot)
    plan = planner.plan(TransportProblem(*endpoints, [CUBE], model))
    assert plan.success, plan.message
    # alpha <= 1 only shrinks the cone: the search cannot find a faster t_step than Coulomb's,
    # to the search's resolution (one bisection step of the bracket, t_step_tolerance per step).
    assert plan.duration >= coulomb_duration - planner.settings.horizon * planner.settings.t_step_tolerance
    check_executed_motion(robot, plan, endpoints[0], [CUBE], FrictionModel.coulomb())  # safe under Coulomb too


def test_a_fifo_swapped_in_after_the_check_is_refused_without_blocking(models_dir, monkeypatch):
    # The name was a regular file when it was checked and is a FIFO when it is opened: the
    # open must not wait for a writer, and the check on the open descriptor refuses it.
    path = models_dir / "model.pt"
    path.write_bytes(b"weights")
    checked = os.stat(path)
    path.unlink()
    os.mkfifo(path)
    monkeypatch.setattr(os, "stat", lambda *args, **kwargs: checked)
    outcome = {}

    def read():
        try:
            read_weights(str(path), models_dir)
        except ModelRefused as error:
            outcome["refused"] = str(error)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout=30)
    monkeypatch.undo()
    if reader.is_alive():
        with open(path, "wb"):  # unblock the reader before failing
            pass
    assert not reader.is_alive(), "opening a FIFO blocked"
    assert "not a regular file" in outcome.get("refused", "")
