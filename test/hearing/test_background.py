"""The background model of the motion: it learns a known law, ignores tones, groups by motion, stores exactly."""

from __future__ import annotations

import numpy as np
import pytest

from hearing import synthetic
from tray_transport.hearing.band_features import BandLayout
from tray_transport.hearing.motion_background import (
    MotionBackground,
    RehearsedBackground,
    StateBasis,
    _grouped_folds,
    band_levels,
)

LAYOUT = BandLayout()


def spectra(states, seed, tone_band=None):
    """Exponential periodogram noise around a mean power P0 (v + 0.1)^2 in every bin (+20 dB a decade of speed),
    and optionally a loud tone (+20 dB) coming and going and wandering among the bins of one band from frame
    to frame (a whine whose frequency and presence no state of the model pins)."""
    rng = np.random.default_rng(seed)
    mean = 1e-9 * (states.tray_speed + 0.1) ** 2
    power = rng.exponential(1.0, (len(states), LAYOUT.all_bins)) * mean[:, None]
    if tone_band is not None:
        bins = tone_band * LAYOUT.bins_per_band + rng.integers(0, LAYOUT.bins_per_band, len(states))
        present = rng.random(len(states)) < 0.3  # and there in a third of the frames only
        power[np.arange(len(states)), bins] += 100 * mean * present
    return power


def fitted(tone_band=None, trim=2):
    states = [synthetic.states(0.8 + 0.03 * k, 0.2 + 0.1 * k) for k in range(10)]
    power = [spectra(s, k, tone_band) for k, s in enumerate(states)]
    return MotionBackground.fit(states, power, [f"m{k}" for k in range(10)], LAYOUT, trim=trim)


def test_it_learns_how_the_sound_rises_with_speed_on_motions_it_did_not_see():
    model, report = fitted()
    probe = synthetic.states(1.0, 0.9)  # a motion not among those fitted (peak 0.9 m/s, 1.0 s)
    prediction = model.predict(probe)
    slow, fast = (int(np.argmin(np.abs(probe.tray_speed - v) + 10 * (probe.times < 0))) for v in (0.2, 0.8))
    rise = prediction.spectrum_db[fast].mean() - prediction.spectrum_db[slow].mean()
    expected = 20 * np.log10((probe.tray_speed[fast] + 0.1) / (probe.tray_speed[slow] + 0.1))
    assert rise == pytest.approx(expected, abs=0.5)
    # Whitened by that spectrum, the band levels of new audio are flat in speed.
    levels = band_levels(spectra(probe, 99), prediction.spectrum_db, LAYOUT, 2)
    assert abs(levels[fast].mean() - levels[slow].mean()) < 1.5
    assert report["folds"] == 5


def test_dropping_each_bands_largest_bins_ignores_a_wandering_tone():
    band = 3  # 5-6 kHz
    spreads = {}
    for trim in (0, 2):
        model, report = fitted(band, trim)
        spreads[trim] = report["band_residual_rms_db"]
    # Trimmed, the tone's band is as steady as the bands without a tone; untrimmed it is not.
    assert spreads[2][band] < 1.3 * np.median(spreads[2])
    assert spreads[0][band] > 2.0 * np.median(spreads[0])


def test_executions_of_one_motion_share_a_fold():
    groups = ["a", "a", "b", "c", "c", "c", "d", "e", "f"]
    fold = _grouped_folds(groups, 5)
    for g in set(groups):
        assert len({fold[i] for i, x in enumerate(groups) if x == g}) == 1
    assert len(set(fold)) == 5
    with pytest.raises(ValueError, match="2 different motions"):
        _grouped_folds(["a", "a"], 5)


def test_the_model_round_trips_through_arrays_and_refuses_a_foreign_shape():
    model, _ = fitted()
    arrays = model.to_arrays()
    again = MotionBackground.from_arrays(LAYOUT, model.basis, arrays)
    probe = synthetic.states(1.0, 0.7)
    one, two = model.predict(probe), again.predict(probe)
    np.testing.assert_array_equal(one.spectrum_db, two.spectrum_db)
    np.testing.assert_array_equal(one.spread_db, two.spread_db)
    with pytest.raises(ValueError, match="coefficients"):
        MotionBackground.from_arrays(LAYOUT, StateBasis(speed_knots=(0.1, 0.5)), arrays)


def test_a_rehearsed_background_is_the_mean_of_its_rehearsals():
    states = synthetic.states(1.0, 0.6)
    power = [spectra(states, k) for k in range(4)]
    rehearsed = RehearsedBackground.from_executions(power, LAYOUT)
    prediction = rehearsed.predict(states)
    np.testing.assert_allclose(prediction.spectrum_db, np.mean([10 * np.log10(p + 1e-16) for p in power], axis=0))
    assert np.all(prediction.spread_db >= 0.2)
    with pytest.raises(ValueError, match="at least 3"):
        RehearsedBackground.from_executions(power[:2], LAYOUT)
    with pytest.raises(ValueError, match="bins"):
        rehearsed.predict(synthetic.states(0.5, 0.6))
