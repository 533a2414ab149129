"""Calibration: its threshold covers the object-free operation it was set on, and its file is atomic and versioned."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hearing import synthetic
from tray_transport.hearing.motion_background import MotionBackground
from tray_transport.hearing.motion_calibration import (
    VERSION,
    Calibration,
    CalibrationError,
    calibrate,
    motion_id,
    score_out_of_fold,
)
from tray_transport.model.trajectory import minimum_jerk


@pytest.fixture(scope="module")
def calibration():
    return synthetic.calibration(44100, count=8)


def test_the_file_round_trips_and_is_written_atomically(calibration, tmp_path):
    path = calibration.save(tmp_path / "hearing" / "calibration.npz")
    assert sorted(p.name for p in path.parent.iterdir()) == ["calibration.npz"]  # no temporary left behind
    again = Calibration.load(path)
    assert again.normalisation == calibration.normalisation
    assert again.settings == calibration.settings and again.layout == calibration.layout
    probe = synthetic.states(1.0, 0.7)
    np.testing.assert_array_equal(
        again.background.predict(probe).band_db, calibration.background.predict(probe).band_db
    )
    assert again.summary["executions"] == 8 and again.summary["audio_s"] > 0


def test_a_file_of_another_version_or_kind_is_refused_with_the_reason(calibration, tmp_path):
    path = calibration.save(tmp_path / "c.npz")
    with np.load(path) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays["meta"]))
    for change, reason in (
        ({"version": VERSION + 1}, "version"),
        ({"format": "something else"}, "not a slip detector"),
    ):
        arrays["meta"] = np.array(json.dumps({**meta, **change}))
        np.savez(tmp_path / "other.npz", **arrays)
        with pytest.raises(CalibrationError, match=reason):
            Calibration.load(tmp_path / "other.npz")
    (tmp_path / "torn.npz").write_bytes(path.read_bytes()[:200])
    with pytest.raises(CalibrationError, match="cannot read"):
        Calibration.load(tmp_path / "torn.npz")


def test_too_little_operation_is_refused():
    executions = [synthetic.execution(synthetic.states(1.0, 0.5), 44100, k, "same") for k in range(3)]
    with pytest.raises(CalibrationError, match="at least 4"):
        calibrate(executions)
    with pytest.raises(CalibrationError, match="2 different motions"):
        calibrate(executions + [synthetic.execution(synthetic.states(1.0, 0.5), 44100, 9, "same")])


def test_the_threshold_lies_above_every_calibration_executions_cusum_out_of_fold():
    executions = [
        synthetic.execution(synthetic.states(0.8 + 0.05 * k, 0.3 + 0.1 * k), 44100, 100 + k, f"m{k}") for k in range(8)
    ]
    result = calibrate(executions)
    _, report = MotionBackground.fit(
        [e.states for e in executions], [e.power for e in executions], [e.motion for e in executions]
    )
    peaks = []
    for execution, prediction in zip(executions, report["out_of_fold"]):
        scorer = score_out_of_fold(
            execution, prediction, result.layout, result.background.trim, result.settings, result.normalisation
        )
        peaks.append(scorer.record.cusum[scorer.listened].max())
    assert max(peaks) * (1 + result.settings.threshold_margin) == pytest.approx(
        result.normalisation.threshold, rel=1e-6
    )


def test_a_motion_is_known_by_its_points():
    names = tuple(f"j{k}" for k in range(6))
    one = minimum_jerk(names, np.zeros(6), np.ones(6), 1.0)
    assert motion_id(one) == motion_id(minimum_jerk(names, np.zeros(6), np.ones(6), 1.0))
    assert motion_id(one) != motion_id(minimum_jerk(names, np.zeros(6), np.ones(6), 1.1))
