"""The alpha(v) MLP: fit, determinism, export and its derivative, persistence (a full disk too),
refusals of data and of fits."""

import errno
import math

import numpy as np
import pytest

from helpers.disk import fill, small_tmpfs
from tray_transport.learning.alpha_model import (
    MAX_VALIDATION_RMSE,
    DegenerateData,
    UnfitModel,
    augment,
    check_fit,
    load_alpha,
    plot_alpha,
    train_alpha,
)
from tray_transport.sim.tray_physics import VibrationModel

TRUE = VibrationModel()


def samples(n=40, seed=0, noise=0.02, low=0.15, high=0.9):
    rng = np.random.default_rng(seed)
    speeds = rng.uniform(low, high, n)
    return speeds, TRUE.alpha_true(speeds, 0.21) + noise * rng.standard_normal(n)


@pytest.fixture(scope="module")
def trained():
    return train_alpha(*samples(), name="pla", material="PLA", mu_s=0.21, provenance="synthetic", seed=3)


def test_fit_matches_the_true_curve_over_the_trained_range(trained):
    model = trained.exported()
    grid = np.linspace(0.15, 0.9, 100)
    rmse = np.sqrt(np.mean((model(grid)[0] - TRUE.alpha_true(grid, 0.21)) ** 2))
    assert rmse <= 0.03
    assert model(np.array([0.0]))[0][0] == pytest.approx(1.0, abs=0.05)  # the augmentation anchors v = 0
    assert trained.info.validation_rmse < 0.05 and trained.info.num_samples == 40


def test_training_is_deterministic_for_a_seed(trained):
    again = train_alpha(*samples(), name="pla", material="PLA", mu_s=0.21, provenance="synthetic", seed=3)
    for key in trained.state:
        assert np.array_equal(trained.state[key].numpy(), again.state[key].numpy())


def test_export_agrees_with_torch_and_its_derivative_with_differences(trained):
    import torch

    from tray_transport.learning.alpha_model import ALPHA_BOUNDS, _network

    network = _network(trained.info.hidden, trained.info.dropout).double()
    network.load_state_dict(trained.state)
    network.eval()
    model = trained.exported()
    speeds = np.linspace(0.0, 3.0, 200)  # the trained range and well beyond it
    with torch.no_grad():
        reference = network(torch.tensor(speeds / trained.speed_scale).reshape(-1, 1)).numpy()[:, 0]
    np.testing.assert_allclose(model(speeds)[0], np.clip(reference, *ALPHA_BOUNDS), atol=1e-12)
    h = 1e-6
    numeric = (model(speeds + h)[0] - model(speeds - h)[0]) / (2 * h)
    kinks = np.abs(numeric - model(speeds)[1]) > 1e-5  # LeakyReLU kinks can fall between +-h
    assert kinks.mean() < 0.1
    # Beyond the trained speeds alpha follows the network's trend (here falling), bounded below.
    top = trained.info.speed_range[1]
    assert model(np.array([top + 0.3]))[0][0] < model(np.array([top]))[0][0]
    alpha, derivative = model(np.array([50.0]))
    assert alpha[0] == pytest.approx(ALPHA_BOUNDS[0]) and derivative[0] == 0.0


def test_save_load_round_trip_and_corrupt_files(trained, tmp_path):
    path = trained.save(tmp_path / "pla.pt")
    loaded = load_alpha(path)
    assert loaded.info == trained.info
    np.testing.assert_array_equal(
        loaded.exported()(np.linspace(0, 1, 7))[0], trained.exported()(np.linspace(0, 1, 7))[0]
    )
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="cannot read"):
        load_alpha(corrupt)
    import torch

    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="is not a"):
        load_alpha(tmp_path / "other.pt")


@pytest.mark.parametrize(
    "speeds, alphas, reason",
    [
        ([0.3, 0.4], [0.9, 0.8], "at least 5"),
        ([0.5] * 6, [0.8] * 6, "within 0.000 m/s"),
        ([0.1, 0.2, np.nan, 0.4, 0.5, 0.6], [0.9] * 6, "NaN"),
        ([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [0.9, 0.8, -0.1, 0.7, 0.6, 0.5], "alphas > 0"),
    ],
)
def test_degenerate_data_is_refused(speeds, alphas, reason):
    with pytest.raises(DegenerateData, match=reason):
        train_alpha(speeds, alphas, name="x", material="x", mu_s=0.2)


def test_augmentation_is_the_papers():
    speeds, alphas = augment(np.array([0.4, 0.6]), np.array([0.8, 0.7]), points=4)
    np.testing.assert_allclose(speeds[:4], [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(alphas[:4], [1.0, 0.95, 0.9, 0.85])


def test_fig5_like_plot(trained, tmp_path):
    speeds, alphas = samples()
    plot_alpha(speeds, alphas, trained.exported(), tmp_path / "alpha.png", reference=lambda v: TRUE.alpha_true(v, 0.21))
    assert (tmp_path / "alpha.png").stat().st_size > 10_000


def test_a_good_fit_passes_the_check(trained):
    check_fit(trained)  # validation RMSE ~0.02 against a bound of MAX_VALIDATION_RMSE
    assert trained.info.validation_rmse < MAX_VALIDATION_RMSE


def test_alphas_from_a_mu_s_of_1e_300_give_a_fit_that_is_refused():
    """alpha = a / (mu_s g) with mu_s 1e-300: samples of ~1e299 the network cannot fit; its
    errors overflow to inf, and check_fit refuses it."""
    speeds, alphas = samples(20)
    tiny = train_alpha(speeds, alphas * 0.21 / 1e-300, name="pla", material="PLA", mu_s=1e-300, epochs=100)
    assert not math.isfinite(tiny.info.validation_rmse) or tiny.info.validation_rmse > 1e200
    with pytest.raises(UnfitModel, match="validation RMSE"):
        check_fit(tiny)


def test_a_fit_worse_than_the_bound_or_with_a_non_finite_weight_is_refused(trained):
    with pytest.raises(UnfitModel, match="above the bound"):
        check_fit(trained, max_validation_rmse=trained.info.validation_rmse / 2)
    broken = type(trained)(trained.info, {k: v.clone() for k, v in trained.state.items()}, trained.speed_scale)
    next(iter(broken.state.values()))[0] = float("nan")
    with pytest.raises(UnfitModel, match="weights"):
        check_fit(broken)


def test_saving_to_a_full_disk_fails_cleanly_and_keeps_the_previous_file(trained, tmp_path):
    with small_tmpfs(tmp_path / "tmpfs", "64k") as directory:
        path = trained.save(directory / "pla_v1.pt")  # ~10 kB
        before = path.read_bytes()
        filler = fill(directory)
        with pytest.raises(OSError) as raised:
            trained.save(directory / "pla_v1.pt")
        assert raised.value.errno == errno.ENOSPC
        with pytest.raises(OSError):
            trained.save(directory / "pla_v2.pt")
        assert sorted(p.name for p in directory.iterdir()) == ["filler", "pla_v1.pt"]  # no temporary file left
        assert path.read_bytes() == before
        filler.unlink()
        assert load_alpha(trained.save(directory / "pla_v2.pt")).info == trained.info
