"""From logged slip events to a published friction model: which events, the fit, its checks.

`select_events` picks the logged events a model of one material is trained on and recomputes each
one's alpha with the model's mu_s (event_log.demand_ratio); `fit_model` fits the paper's MLP
(alpha_model.train_alpha, optionally warm-started), refuses a fit that does not validate
(alpha_model.check_fit) and makes it safe (safe_alpha.with_safe_alpha). The trainer's request
and its online refresh (learning.online_refresh) both go through them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from tray_transport.learning.alpha_model import MAX_VALIDATION_RMSE, TrainedAlpha, check_fit, train_alpha
from tray_transport.learning.event_log import COLLECTION, OPERATION, ORIGINS, LoggedSlip, demand_ratio
from tray_transport.learning.safe_alpha import SafeAlpha, SafeAlphaSettings, with_safe_alpha
from tray_transport.physics.friction import STANDARD_GRAVITY

MAX_EVIDENCE_ALPHA = 1.1  # a slip's alpha above this (more friction than Coulomb's) is left out of training
ALL_ORIGINS = "all"
TRAIN_ON = (ALL_ORIGINS, *ORIGINS)  # which events a model is trained on: all, or those of one origin


def origins_of(train_on: str) -> tuple[str, ...]:
    """The event origins (event_log.ORIGINS) that `train_on` (one of TRAIN_ON) selects."""
    if train_on not in TRAIN_ON:
        raise ValueError(f"train_on must be one of {TRAIN_ON}, got {train_on!r}")
    return ORIGINS if train_on == ALL_ORIGINS else (train_on,)


def matches(event: LoggedSlip, material: str, origins: Sequence[str] = ORIGINS) -> bool:
    """Whether a model of `material` ("" for every material) trained on `origins` uses this event."""
    return (not material or event.material == material) and event.origin in origins


@dataclasses.dataclass(frozen=True)
class Selection:
    """The events a model is trained on and their evidence: speeds (m/s) and alphas (recomputed with mu_s)."""

    events: list[LoggedSlip]
    speeds: np.ndarray
    alphas: np.ndarray
    considered: int  # events of the log that were looked at
    vacuous: int  # selected events left out for an alpha above MAX_EVIDENCE_ALPHA

    @property
    def operation(self) -> int:
        """Events of the cell's own transports (heard against the motion model)."""
        return sum(e.origin == OPERATION for e in self.events)

    @property
    def collection(self) -> int:
        """Events of the collection (heard against a rehearsal)."""
        return sum(e.origin == COLLECTION for e in self.events)

    def describe(self) -> str:
        """'K events (M operation, L collection)' and what was left out."""
        text = f"{len(self.events)} events ({self.operation} operation, {self.collection} collection)"
        return text + (f", {self.vacuous} with alpha above {MAX_EVIDENCE_ALPHA} left out" if self.vacuous else "")


def select_events(
    events: Sequence[LoggedSlip],
    material: str,
    mu_s: float,
    *,
    object_name: str = "",
    since_ns: int = 0,
    origins: Sequence[str] = ORIGINS,
    gravity: float = STANDARD_GRAVITY,
) -> Selection:
    """The events of `material` ("" for all), `object_name` ("" for all), stamped at or after `since_ns`, of
    `origins`, with their alpha for `mu_s`.

    alpha_true <= alpha is all a slip proves; above MAX_EVIDENCE_ALPHA (more than Coulomb's friction,
    beyond a tilt-measured mu_s's error) it proves nothing, and one such value ruins a least-squares fit:
    those are left out (counted in `vacuous`).
    """
    chosen = [
        e
        for e in events
        if matches(e, material, origins)
        and (not object_name or e.object_name == object_name)
        and e.stamp_ns >= since_ns
    ]
    alphas = np.array([demand_ratio(e, mu_s, gravity) for e in chosen], dtype=float)
    informative = alphas <= MAX_EVIDENCE_ALPHA
    kept = [e for e, keep in zip(chosen, informative) if keep]
    speeds = np.array([e.speed for e in kept], dtype=float)
    return Selection(kept, speeds, alphas[informative], len(events), int(np.sum(~informative)))


@dataclasses.dataclass(frozen=True)
class FitSettings:
    """How a model is fitted and checked (the trainer's settings)."""

    epochs: int = 1500
    seed: int = 0
    min_samples: int = 5
    validation_fraction: float = 0.2  # of the events held out (a seeded random split) to validate the fit on
    max_validation_rmse: float = MAX_VALIDATION_RMSE
    safe: SafeAlphaSettings = SafeAlphaSettings()


def fit_model(
    selection: Selection,
    *,
    name: str,
    material: str,
    mu_s: float,
    version: int,
    provenance: str,
    settings: FitSettings,
    initial: TrainedAlpha | None = None,
    events_in_log: int | None = None,
) -> tuple[TrainedAlpha, SafeAlpha]:
    """The model of `selection`'s events, with its safe alpha (what the planner gets), and that fit.

    Raises alpha_model.DegenerateData (too few events, too narrow a speed range), alpha_model.UnfitModel
    (its held-out validation fails) or safe_alpha.TooFewOnsets / UnsafeModel (its safe alpha claims more
    friction than the events allow). initial: warm-start from this model (alpha_model.train_alpha).
    """
    trained = train_alpha(
        selection.speeds,
        selection.alphas,
        name=name,
        material=material,
        mu_s=mu_s,
        version=version,
        provenance=provenance,
        seed=settings.seed,
        epochs=settings.epochs,
        validation_fraction=settings.validation_fraction,
        min_samples=settings.min_samples,
        initial=initial,
        events_in_log=events_in_log,
    )
    check_fit(trained, settings.max_validation_rmse)
    return with_safe_alpha(trained, selection.speeds, selection.alphas, settings.safe)
