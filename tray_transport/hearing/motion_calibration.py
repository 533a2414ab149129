"""Calibration of the slip detector on object-free operation of any motions, and its storage.

`calibrate` takes object-free executions (audio and the executed motion's states on the 2 ms
bins; no slide can be in them) of any motions and
1. fits the background model of the motion (`background.MotionBackground`: the spectrum and the
   whitened band levels as functions of the motion state, spread included) with cross-validation
   grouped by motion;
2. scores every execution with a model that did not see its motion (out of fold), through the
   detector's own scorer (`slip_detector.ExecutionScorer`: gain tracking included, with
   `reference_objects` on the tray for where the gain is tracked), and normalises the evidence
   to zero mean and unit spread over the listened bins;
3. runs the CUSUM over every execution (no gate, no checks: the worst case) and sets the
   threshold to the largest value any reached, times (1 + threshold_margin).
The threshold is thus set on motions the model had not seen, as every motion in operation is.

`Calibration.save` writes one .npz (format `FORMAT`, version `VERSION`) atomically: to a
temporary file in the same folder, flushed and fsynced, then renamed, so that a reader (the
node, the offline CLI) sees the old file or the new one, never a torn one. `Calibration.load`
checks the format, the version and every array's shape, raising CalibrationError.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tray_transport.hearing.band_features import BandLayout, band_features
from tray_transport.hearing.detector_settings import DetectorSettings, GainEstimate, Normalisation
from tray_transport.hearing.evidence_scorer import ExecutionScorer
from tray_transport.hearing.motion_background import (
    BackgroundPrediction,
    MotionBackground,
    RehearsedBackground,
    StateBasis,
    band_levels,
)
from tray_transport.hearing.motion_state import BIN_S, MotionStates, bin_times, motion_states
from tray_transport.hearing.slip_detector import StreamingSlipDetector
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData

FORMAT = "tray_transport.hearing.calibration"
VERSION = 1
LEAD_S = 0.1  # s of audio before the motion start heard with each execution (the arm at rest)
TAIL_S = 0.1  # s after its end
CALIBRATION_FILE = "slip_calibration.npz"  # the calibration's file name in a folder (the node's data_dir, the CLI's)
# Where the gain is tracked while calibrating: an object at the tray's centre, of a low mu_s.
REFERENCE_OBJECTS = (TransportedObject("reference", (0.0, 0.0, 0.03), 0.25),)


class CalibrationError(ValueError):
    """A calibration that cannot be made or read; the message says why."""


def motion_id(executed: JointTrajectoryData) -> str:
    """Identifies a motion by its points (executions of one motion are one group in cross-validation)."""
    digest = hashlib.sha1()
    digest.update(np.round(executed.positions, 6).tobytes())
    digest.update(np.round(executed.times, 6).tobytes())
    return digest.hexdigest()[:16]


@dataclasses.dataclass
class CalibrationExecution:
    """One object-free execution, as the calibration uses it."""

    states: MotionStates  # bins from -LEAD_S to the end + TAIL_S, demand ratios of REFERENCE_OBJECTS
    power: np.ndarray  # (T, F) full scale^2
    motion: str  # motion_id
    sample_rate: int
    audio_seconds: float  # s of audio it heard (the listened bins)


def calibration_execution(
    robot: TrayRobot,
    executed: JointTrajectoryData,
    audio,
    audio_start: float,
    sample_rate: int,
    layout: BandLayout = BandLayout(),
    reference_objects: Sequence[TransportedObject] = REFERENCE_OBJECTS,
) -> CalibrationExecution:
    """An object-free execution: its executed motion (t = 0 at its start) and its audio (audio[0] at audio_start s)."""
    times = bin_times(executed.duration, LEAD_S, TAIL_S, layout.bin_s)
    states = motion_states(robot, executed, times, reference_objects)
    features = band_features(audio, audio_start, sample_rate, times, layout)
    return CalibrationExecution(
        states, features.power, motion_id(executed), int(sample_rate), float(len(times) * layout.bin_s)
    )


@dataclasses.dataclass
class Calibration:
    """What the detector needs from calibration (see the module docstring)."""

    layout: BandLayout
    background: MotionBackground
    settings: DetectorSettings
    normalisation: Normalisation
    summary: dict  # executions, motions, seconds of audio, sample rates, fit errors, date

    # Listening ---------------------------------------------------------------------------------
    def detector(
        self,
        states: MotionStates,
        sample_rate: int,
        motion_start_index: int,
        gain_prior: GainEstimate = GainEstimate(),
        rehearsed: RehearsedBackground | None = None,
        settings: DetectorSettings | None = None,
    ) -> StreamingSlipDetector:
        """A detector for one execution; `rehearsed` replaces the motion model by a per-trajectory reference."""
        prediction = (rehearsed or self.background).predict(states)
        return StreamingSlipDetector(
            states,
            prediction,
            self.layout,
            self.background.trim,
            self.normalisation,
            sample_rate,
            motion_start_index,
            settings or self.settings,
            gain_prior,
        )

    # Storage ----------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write atomically (temporary file, fsync, rename); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": FORMAT,
            "version": VERSION,
            "layout": self.layout.to_dict(),
            "basis": self.background.basis.to_dict(),
            "settings": self.settings.to_dict(),
            "normalisation": dataclasses.asdict(self.normalisation),
            "summary": self.summary,
        }
        temporary = path.with_name(path.name + ".tmp")
        with open(temporary, "wb") as stream:
            np.savez(stream, meta=np.array(json.dumps(meta)), **self.background.to_arrays())
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration written by `save`; CalibrationError says what is wrong with it."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                if meta.get("format") != FORMAT:
                    raise CalibrationError(f"{path} is not a slip detector calibration (format {meta.get('format')!r})")
                if meta.get("version") != VERSION:
                    raise CalibrationError(
                        f"{path} is a calibration of version {meta.get('version')}; this detector "
                        f"reads version {VERSION}: calibrate again"
                    )
                layout = BandLayout(**meta["layout"])
                basis = StateBasis.from_dict(meta["basis"])
                background = MotionBackground.from_arrays(layout, basis, data)
                normalisation = Normalisation(**meta["normalisation"])
                settings = DetectorSettings.from_dict(meta["settings"])
        except CalibrationError:
            raise
        except (OSError, EOFError, KeyError, ValueError, TypeError, zipfile.BadZipFile, json.JSONDecodeError) as error:
            raise CalibrationError(f"cannot read the calibration {path}: {error}") from error
        if not (normalisation.spread > 0 and np.isfinite(normalisation.mean) and normalisation.threshold > 0):
            raise CalibrationError(f"{path}: bad normalisation {normalisation}")
        return cls(layout, background, settings, normalisation, meta.get("summary", {}))


def score_out_of_fold(
    execution: CalibrationExecution,
    prediction: BackgroundPrediction,
    layout: BandLayout,
    trim: int,
    settings: DetectorSettings,
    normalisation: Normalisation | None,
) -> ExecutionScorer:
    """Run the detector's scorer over a calibration execution (no decisions)."""
    scorer = ExecutionScorer(execution.states, prediction, layout, trim, settings, normalisation, GainEstimate())
    levels = band_levels_of(execution, prediction, layout, trim)
    for i in range(len(execution.states)):
        scorer.step(i, levels[i])
    return scorer


def band_levels_of(
    execution: CalibrationExecution, prediction: BackgroundPrediction, layout: BandLayout, trim: int
) -> np.ndarray:
    """(T, B + 1) band levels of a calibration execution whitened by `prediction`, dB."""
    return band_levels(execution.power, prediction.spectrum_db, layout, trim)


def calibrate(
    executions: Sequence[CalibrationExecution],
    settings: DetectorSettings = DetectorSettings(),
    layout: BandLayout = BandLayout(),
    basis: StateBasis = StateBasis(),
    trim: int = 2,
    folds: int = 5,
) -> Calibration:
    """The calibration from object-free executions (see the module docstring); CalibrationError if too few."""
    if len(executions) < 4:
        raise CalibrationError(
            f"{len(executions)} object-free executions: calibration needs at least 4, of 2 or more motions"
        )
    rates = sorted({e.sample_rate for e in executions})
    try:
        background, report = MotionBackground.fit(
            [e.states for e in executions],
            [e.power for e in executions],
            [e.motion for e in executions],
            layout,
            basis,
            trim,
            folds,
        )
    except ValueError as error:
        raise CalibrationError(str(error)) from error
    out_of_fold = report["out_of_fold"]
    # The evidence's normalisation over the listened bins of motions the model had not seen.
    raw = []
    for execution, prediction in zip(executions, out_of_fold):
        scorer = score_out_of_fold(execution, prediction, layout, trim, settings, None)
        raw.append(scorer.raw_mean_z[scorer.listened])
    pooled = np.concatenate(raw)
    provisional = Normalisation(float(np.mean(pooled)), float(np.std(pooled)), float("inf"))
    # The CUSUM's largest values: first with the level tracking never held, then held above a
    # fraction of that threshold, as it is when listening (holding lets an excursion grow further).
    for _ in range(2):
        maxima = []
        for execution, prediction in zip(executions, out_of_fold):
            scorer = score_out_of_fold(execution, prediction, layout, trim, settings, provisional)
            maxima.append(float(scorer.record.cusum[scorer.listened].max()))
        threshold = max(max(maxima) * (1.0 + settings.threshold_margin), 1e-6)
        provisional = Normalisation(provisional.mean, provisional.spread, threshold)
    normalisation = provisional
    listened = sum(
        float(np.count_nonzero((e.states.times >= 0) & (e.states.times <= e.states.duration))) * BIN_S
        for e in executions
    )
    summary = {
        "executions": len(executions),
        "motions": len({e.motion for e in executions}),
        "audio_s": round(sum(e.audio_seconds for e in executions), 3),
        "motion_s": round(listened, 3),
        "sample_rates": rates,
        "spectrum_cv_rms_db": report["spectrum_cv_rms_db"][report["spectrum_ridge_weight"]],
        "band_cv_rms_db": report["band_cv_rms_db"][report["band_ridge_weight"]],
        "band_residual_rms_db": [round(x, 3) for x in report["band_residual_rms_db"]],
        "cusum_maxima_quantiles": {q: round(float(np.quantile(maxima, q)), 3) for q in (0.5, 0.9, 1.0)},
        "max_tray_speed": round(max(float(e.states.tray_speed.max()) for e in executions), 3),
        "max_joint_speed": round(max(float(e.states.joint_speeds.max()) for e in executions), 3),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    return Calibration(layout, background, settings, normalisation, summary)
