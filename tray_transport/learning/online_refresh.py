"""Online refresh: a friction model retrained from the slip events logged since it was trained.

The policy (issue #17, "online refresh from the cell's own transports"):

- When: `RefreshTracker` counts, for every model it tracks (the latest the trainer published under
  each name), the logged events that model trains on (its material, of the origins trained on) since
  it was adopted or since the last refresh attempt; at `refresh_after_events` the model is due. An
  attempt resets the count whatever its outcome, so a refused candidate is tried again only once that
  many more events are in. `refresh` itself checks again against the log it reads (a request may have
  trained on those events meanwhile): fewer than `refresh_after_events` new events is NOT_DUE.
- What: every logged event of the model's material and origins (alpha recomputed with the model's
  mu_s: training.select_events), warm-started from the current model's weights (alpha_model.train_alpha
  `initial`) for `epochs`: from a model of the same law, 300 epochs reach the fit that 1500 cold ones
  do, in a fifth of the time or less (bench/bench_online_refresh.py). The published curve is the
  safe alpha of the events (learning.safe_alpha), which does not depend on the MLP: the warm start
  speeds up the MLP that is validated and saved with it.
- Validation on held-out events: train_alpha's seeded random split (`fit.validation_fraction`, seed
  `fit.seed`) and its RMSE bound (alpha_model.check_fit). Random rather than the newest: the newest
  events are what the refresh is for, and a candidate trained without them would not have learned
  from them; they are checked below instead, all of them.
- Refused when it is less conservative than its evidence. A slip heard at speed v with alpha_i
  proves alpha_true(v) <= alpha_i; a model claiming more there is unsafe. The candidate's published
  (safe) alpha is refused if more than `max_contradicted_fraction` of the new events lie more than
  `tolerance` below it (the detector's timing scatters alpha both ways, so a few may), or if at any new
  event that contradicts the previous model (alpha_i below it by more than `tolerance`) it claims more
  than the previous model did: there the evidence says the previous alpha was too high, and a refresh
  may only move towards it. The safe alpha's own check on all the events (safe_alpha.with_safe_alpha)
  applies too.

A refused candidate leaves the current model in force. Speeds in m/s, alpha dimensionless.
"""

from __future__ import annotations

import dataclasses
import enum
import threading
from collections.abc import Sequence

import numpy as np

from tray_transport.learning.alpha_model import DegenerateData, TrainedAlpha, UnfitModel
from tray_transport.learning.event_log import ORIGINS, LoggedSlip
from tray_transport.learning.safe_alpha import SafeAlpha, TooFewOnsets, UnsafeModel
from tray_transport.learning.training import FitSettings, Selection, fit_model, matches, select_events
from tray_transport.physics.friction import FrictionScale


class RefreshOutcome(enum.Enum):
    NOT_DUE = "not due"
    REFRESHED = "refreshed"
    REFUSED_DATA = "refused: the events cannot support a model"
    REFUSED_FIT = "refused: the candidate does not validate on its held-out events"
    REFUSED_UNSAFE = "refused: the candidate is less conservative than its evidence"


@dataclasses.dataclass(frozen=True)
class RefreshSettings:
    """When a model is refreshed and what a candidate must pass."""

    refresh_after_events: int = 10  # new events (of the model's material and origins) that make it due
    epochs: int = 300  # of the warm-started training
    tolerance: float = 0.02  # alpha a new event may lie below the candidate before it contradicts it
    max_contradicted_fraction: float = 0.1  # of the new events that may contradict the candidate
    origins: tuple[str, ...] = ORIGINS  # of the events trained on (event_log.ORIGINS)
    fit: FitSettings = FitSettings()  # seed, split, validation bound, safe alpha (its epochs are not used)

    def __post_init__(self) -> None:
        if self.refresh_after_events < 1 or self.epochs < 1:
            raise ValueError("refresh_after_events and epochs must be >= 1")
        if not (self.tolerance >= 0.0 and 0.0 <= self.max_contradicted_fraction < 1.0):
            raise ValueError("tolerance must be >= 0 and max_contradicted_fraction in [0, 1)")
        if not self.origins or set(self.origins) - set(ORIGINS):
            raise ValueError(f"origins must be some of {ORIGINS}, got {self.origins}")


@dataclasses.dataclass(frozen=True)
class CurrentModel:
    """The model in force under its name, and the log's event count when it was trained."""

    trained: TrainedAlpha
    events_in_log: int


@dataclasses.dataclass(frozen=True)
class RefreshResult:
    """What a refresh did: the outcome and why; the new model (with its safe alpha) when REFRESHED."""

    outcome: RefreshOutcome
    reason: str
    new_events: int = 0  # events since the current model, of its material and origins
    selection: Selection | None = None  # what the candidate was trained on
    model: TrainedAlpha | None = None
    safe: SafeAlpha | None = None

    @property
    def refused(self) -> bool:
        return self.outcome not in (RefreshOutcome.NOT_DUE, RefreshOutcome.REFRESHED)


def new_events(current: CurrentModel, events: Sequence[LoggedSlip], origins: Sequence[str]) -> list[LoggedSlip]:
    """The events logged after `current` was trained that it would train on. A log holding fewer events
    than when the model was trained (replaced meanwhile) is new all of it."""
    start = current.events_in_log if current.events_in_log <= len(events) else 0
    return [e for e in events[start:] if matches(e, current.trained.info.material, origins)]


def contradicted(model: FrictionScale, speeds: np.ndarray, alphas: np.ndarray, tolerance: float) -> np.ndarray:
    """Which slips (speed m/s, alpha) lie more than `tolerance` below model(speed): the model claims
    more friction than they prove."""
    speeds = np.asarray(speeds, dtype=float)
    if not speeds.size:
        return np.zeros(0, dtype=bool)
    return np.asarray(alphas, dtype=float) < np.asarray(model(speeds)[0], dtype=float) - tolerance


def check_against_evidence(
    candidate: FrictionScale,
    previous: FrictionScale,
    speeds: np.ndarray,
    alphas: np.ndarray,
    settings: RefreshSettings,
) -> None:
    """UnsafeModel if `candidate` is less conservative than the new slips (speeds m/s, alphas) allow (the
    module's policy): too many of them below it, or above `previous` where they contradict `previous`."""
    against_candidate = contradicted(candidate, speeds, alphas, settings.tolerance)
    if against_candidate.size and against_candidate.mean() > settings.max_contradicted_fraction:
        worst = int(np.argmax(np.asarray(candidate(speeds)[0]) - alphas))
        raise UnsafeModel(
            f"{int(against_candidate.sum())} of the {len(speeds)} new slips lie more than {settings.tolerance} below "
            f"it (at most {100 * settings.max_contradicted_fraction:.0f} % may), e.g. alpha {alphas[worst]:.3f} "
            f"heard at {speeds[worst]:.3f} m/s where it claims {float(candidate(speeds[worst : worst + 1])[0][0]):.3f}"
        )
    against_previous = contradicted(previous, speeds, alphas, settings.tolerance)
    raised = against_previous & (np.asarray(candidate(speeds)[0]) > np.asarray(previous(speeds)[0]) + 1e-9)
    if np.any(raised):
        index = int(np.flatnonzero(raised)[0])
        raise UnsafeModel(
            f"at {speeds[index]:.3f} m/s the new slip (alpha {alphas[index]:.3f}) says the previous model was too "
            f"high ({float(previous(speeds[index : index + 1])[0][0]):.3f}), and it claims more still "
            f"({float(candidate(speeds[index : index + 1])[0][0]):.3f})"
        )


def refresh(
    current: CurrentModel, events: Sequence[LoggedSlip], version: int, settings: RefreshSettings, source: str = ""
) -> RefreshResult:
    """Retrain `current` on `events` (the whole log, oldest first) as version `version` if it is due and the
    candidate passes (the module's policy). source: where the events are (for the provenance)."""
    info = current.trained.info
    new = new_events(current, events, settings.origins)
    if len(new) < settings.refresh_after_events:
        return RefreshResult(
            RefreshOutcome.NOT_DUE, f"{len(new)} new events of {settings.refresh_after_events}", len(new)
        )
    selection = select_events(events, info.material, info.mu_s, origins=settings.origins)
    evidence = select_events(new, info.material, info.mu_s, origins=settings.origins)
    provenance = (
        f"online refresh of v{info.version} from {selection.describe()}"
        + (f" in {source}" if source else "")
        + f", {len(new)} of them new"
    )
    fit = dataclasses.replace(settings.fit, epochs=settings.epochs)
    try:
        trained, safe = fit_model(
            selection,
            name=info.name,
            material=info.material,
            mu_s=info.mu_s,
            version=version,
            provenance=provenance,
            settings=fit,
            initial=current.trained,
            events_in_log=len(events),
        )
        check_against_evidence(
            trained.exported(), current.trained.exported(), evidence.speeds, evidence.alphas, settings
        )
    except (DegenerateData, TooFewOnsets) as error:
        return RefreshResult(RefreshOutcome.REFUSED_DATA, str(error), len(new), selection)
    except UnfitModel as error:
        return RefreshResult(RefreshOutcome.REFUSED_FIT, str(error), len(new), selection)
    except UnsafeModel as error:
        return RefreshResult(RefreshOutcome.REFUSED_UNSAFE, str(error), len(new), selection)
    return RefreshResult(RefreshOutcome.REFRESHED, provenance, len(new), selection, trained, safe)


@dataclasses.dataclass
class _Track:
    current: CurrentModel
    since_attempt: int  # events it trains on logged since it was adopted or last attempted


class RefreshTracker:
    """The models the trainer refreshes (the latest it published under each name) and which are due.

    Thread-safe: the trainer's log callback observes events while its training threads adopt models.
    """

    def __init__(self) -> None:
        self._tracks: dict[str, _Track] = {}
        self._lock = threading.Lock()

    def adopt(self, trained: TrainedAlpha, events_in_log: int, since_attempt: int = 0) -> None:
        """`trained` is now the model in force under its name, trained when the log held `events_in_log`
        events; `since_attempt` of the events it trains on were logged after it."""
        with self._lock:
            self._tracks[trained.info.name] = _Track(CurrentModel(trained, events_in_log), since_attempt)

    def observe(self, event: LoggedSlip, refresh_after_events: int, origins: Sequence[str] = ORIGINS) -> list[str]:
        """Count a newly logged event; the names of the models now due (in the order adopted)."""
        with self._lock:
            for track in self._tracks.values():
                if matches(event, track.current.trained.info.material, origins):
                    track.since_attempt += 1
        return self.due(refresh_after_events)

    def due(self, refresh_after_events: int) -> list[str]:
        """The names of the models due (in the order adopted): `refresh_after_events` or more of their
        events logged since they were adopted or last attempted, whether or not an event just came."""
        with self._lock:
            return [name for name, track in self._tracks.items() if track.since_attempt >= refresh_after_events]

    def attempt(self, name: str) -> None:
        """A refresh of `name` is under way: its count starts again."""
        with self._lock:
            if name in self._tracks:
                self._tracks[name].since_attempt = 0

    def current(self, name: str) -> CurrentModel | None:
        with self._lock:
            track = self._tracks.get(name)
            return None if track is None else track.current

    def since_attempt(self, name: str) -> int:
        with self._lock:
            track = self._tracks.get(name)
            return 0 if track is None else track.since_attempt
