"""The background model far outside the motions it was calibrated on: bounded, finite predictions."""

from __future__ import annotations

import warnings

import numpy as np

from hearing import synthetic
from tray_transport.hearing.band_features import BandLayout
from tray_transport.hearing.motion_background import MAX_SPECTRUM_DB, MotionBackground, spectrum_db

LAYOUT = BandLayout()


def test_a_motion_far_faster_than_any_calibrated_predicts_no_power_beyond_full_scale():
    """Calibrated on slow motions (peak 0.05-0.2 m/s), asked about one at 3 m/s: the power-law ramps
    extrapolate, and an unbounded prediction overflowed 10^(S/10) in the scorer (inf background energy)."""
    states = [synthetic.states(0.8 + 0.05 * k, 0.05 + 0.03 * k) for k in range(6)]
    rng = np.random.default_rng(0)
    power = [
        rng.exponential(1.0, (len(s), LAYOUT.all_bins)) * 1e-9 * (1 + 50 * s.tray_speed[:, None]) ** 4 for s in states
    ]
    model, _ = MotionBackground.fit(states, power, [f"m{k}" for k in range(6)], LAYOUT)
    fast = synthetic.states(0.5, 3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow in 10 ** (S / 10) is a RuntimeWarning
        prediction = model.predict(fast)
        energy = np.sum(10.0 ** (prediction.spectrum_db / 10.0), axis=1)
    assert np.all(np.isfinite(energy)) and np.all(np.isfinite(prediction.spread_db))
    assert prediction.spectrum_db.max() <= MAX_SPECTRUM_DB and prediction.spectrum_db.min() >= spectrum_db(0.0)
