"""The online refresh's policy (learning.online_refresh) against a closed-form law of alpha.

Slips are drawn from alpha(v) = 1 - 0.25 v^2 (falling with speed, 0.75 at 1 m/s) with 0.005 of noise:
a heard slip at v with alpha_i proves alpha_true(v) <= alpha_i, so a published alpha above the heard
slips (beyond a tolerance) is unsafe and a refresh that would publish one is refused.
"""

import json

import numpy as np
import pytest

from tray_transport.learning.alpha_model import train_alpha
from tray_transport.learning.event_log import COLLECTION, OPERATION, LoggedSlip, SlipLog, check_slip
from tray_transport.learning.online_refresh import (
    CurrentModel,
    RefreshOutcome,
    RefreshSettings,
    RefreshTracker,
    check_against_evidence,
    new_events,
    refresh,
)
from tray_transport.learning.safe_alpha import UnsafeModel
from tray_transport.learning.training import FitSettings, fit_model, origins_of, select_events
from tray_transport.physics.friction import STANDARD_GRAVITY, SampledFrictionScale

MU_S = 0.21
NOISE = 0.005


def law(speed):
    return 1.0 - 0.25 * np.asarray(speed, dtype=float) ** 2


def slips(n, low, high, seed, background="rehearsed", material="PLA", offset=0.0, first_stamp=0):
    """n slips of the law (+ offset) at speeds uniform in [low, high] m/s, on a level tray."""
    rng = np.random.default_rng(seed)
    out = []
    for i, speed in enumerate(rng.uniform(low, high, n)):
        alpha = float(law(speed)) + offset + NOISE * float(rng.standard_normal())
        out.append(
            LoggedSlip(
                stamp_ns=first_stamp + i,
                onset_ns=first_stamp + i,
                object_name="cube",
                material=material,
                mu_s=MU_S,
                speed=float(speed),
                acceleration=alpha * MU_S * STANDARD_GRAVITY,
                alpha=alpha,
                score=5.0,
                background=background,
                confidence=0.9,
            )
        )
    return out


FIT = FitSettings(epochs=1500, seed=0)


@pytest.fixture(scope="module")
def collected():
    """30 collection slips at 0.15-0.9 m/s and the model trained on them (v1), as a request trains it."""
    events = slips(30, 0.15, 0.9, seed=1)
    selection = select_events(events, "PLA", MU_S)
    trained, _ = fit_model(
        selection, name="pla", material="PLA", mu_s=MU_S, version=1, provenance="test", settings=FIT, events_in_log=30
    )
    return events, CurrentModel(trained, 30)


@pytest.fixture(scope="module")
def refreshed(collected):
    """20 slips of the cell's own transports at 0.9-1.3 m/s, faster than collected, and the refresh they bring."""
    events, current = collected
    operation = slips(20, 0.9, 1.3, seed=2, background="motion", first_stamp=1000)
    settings = RefreshSettings(refresh_after_events=20, fit=FIT)
    return operation, refresh(current, events + operation, 2, settings, source="log")


def test_a_refresh_from_faster_operation_slips_learns_them_and_stays_below_them(collected, refreshed):
    _, current = collected
    operation, result = refreshed
    assert result.outcome is RefreshOutcome.REFRESHED, result.reason
    model = result.model
    assert model.info.version == 2 and model.info.events_in_log == 50 and model.info.num_samples == 50
    assert (
        "50 events (20 operation, 30 collection)" in model.info.provenance and "20 of them new" in model.info.provenance
    )
    speeds = np.array([e.speed for e in operation])
    alphas = np.array([e.alpha for e in operation])
    published = model.exported()(speeds)[0]
    assert np.all(published <= alphas + 0.02), "the refreshed alpha claims more friction than slips heard"
    # 3 noise sd below the law everywhere, never above it (a lower bound of the truth)
    grid = np.linspace(0.0, 1.3, 131)
    assert np.all(model.exported()(grid)[0] <= law(grid) + 3 * NOISE)
    # The previous model stopped at its fastest slip (0.9 m/s + the speed_limit margin); the refresh
    # reaches the new speeds: near the law at 1.2 m/s, not at the floor.
    assert current.trained.exported()(np.array([1.2]))[0][0] == pytest.approx(0.05)
    assert model.exported()(np.array([1.2]))[0][0] >= law(1.2) - 0.1
    assert model.speed_scale == current.trained.speed_scale  # warm-started: the previous input scaling


def test_the_trigger_counts_new_events_of_the_models_material_and_origins(collected):
    events, current = collected
    settings = RefreshSettings(refresh_after_events=5, fit=FIT)
    glass = slips(10, 0.2, 0.8, seed=3, material="glass", first_stamp=2000)
    four = slips(4, 0.2, 0.8, seed=4, background="motion", first_stamp=3000)
    log = events + glass + four
    assert len(new_events(current, log, settings.origins)) == 4  # the glass slips are not PLA's
    result = refresh(current, log, 2, settings)
    assert result.outcome is RefreshOutcome.NOT_DUE and result.new_events == 4 and result.model is None
    # Only collection events: the four operation slips do not count.
    assert new_events(current, log, origins_of(COLLECTION)) == []
    assert len(new_events(current, log, origins_of(OPERATION))) == 4

    tracker = RefreshTracker()
    tracker.adopt(current.trained, 30)
    assert [tracker.observe(e, 5) for e in glass] == [[]] * 10
    assert [tracker.observe(e, 5) for e in four] == [[]] * 4
    fifth = slips(1, 0.5, 0.5, seed=5, first_stamp=4000)[0]
    assert tracker.observe(fifth, 5) == ["pla"]
    assert tracker.observe(fifth, 5) == ["pla"]  # due until attempted
    assert tracker.due(5) == ["pla"] and tracker.due(7) == []  # without another event: 6 counted
    tracker.attempt("pla")
    assert tracker.since_attempt("pla") == 0 and tracker.observe(fifth, 5) == []
    assert tracker.observe(fifth, 5, origins=origins_of(OPERATION)) == []  # a collection event, not counted
    assert tracker.since_attempt("pla") == 1


def test_a_candidate_above_a_heard_slip_is_refused_and_one_below_passes():
    speeds, alphas = np.array([0.3, 0.5, 0.7]), np.array([0.95, 0.90, 0.85])
    settings = RefreshSettings(tolerance=0.02, max_contradicted_fraction=0.1)
    low = SampledFrictionScale([0.0, 1.0], [0.9, 0.8])  # at or below every slip
    check_against_evidence(low, low, speeds, alphas, settings)
    high = SampledFrictionScale([0.0, 1.0], [0.96, 0.86])  # 0.04 above the slip at 0.7 m/s, within 0.02 of the rest
    with pytest.raises(UnsafeModel, match="1 of the 3 new slips"):
        check_against_evidence(high, low, speeds, alphas, settings)
    # A third may be contradicted: then the candidate must still not claim more than the previous model
    # did where the slips say the previous one was too high.
    lenient = RefreshSettings(tolerance=0.02, max_contradicted_fraction=0.4)
    check_against_evidence(high, SampledFrictionScale([0.0, 1.0], [1.0, 0.95]), speeds, alphas, lenient)  # 0.965
    with pytest.raises(UnsafeModel, match="previous model was too high"):  # 0.873 at 0.7 m/s: the candidate is higher
        check_against_evidence(high, SampledFrictionScale([0.0, 1.0], [0.95, 0.84]), speeds, alphas, lenient)


def test_a_few_operation_slips_far_below_the_collection_are_a_refused_refresh(collected):
    """Three slips 0.15 below the law among thirty at it: the safe fit, made for scattered evidence, keeps
    its curve above them; the refresh is refused rather than publishing more friction than they allow."""
    events, current = collected
    low = slips(3, 0.45, 0.55, seed=6, background="motion", offset=-0.15, first_stamp=5000)
    result = refresh(current, events + low, 2, RefreshSettings(refresh_after_events=3, fit=FIT))
    assert result.outcome is RefreshOutcome.REFUSED_UNSAFE and result.refused and result.model is None
    assert "new slips lie more than 0.02 below" in result.reason


def test_a_candidate_that_does_not_validate_or_has_no_data_is_refused(collected):
    events, current = collected
    new = slips(10, 0.2, 0.9, seed=7, background="motion", first_stamp=6000)
    strict = RefreshSettings(refresh_after_events=10, fit=FitSettings(max_validation_rmse=1e-6))
    result = refresh(current, events + new, 2, strict)
    assert result.outcome is RefreshOutcome.REFUSED_FIT and "validation RMSE" in result.reason
    operation_only = RefreshSettings(refresh_after_events=1, origins=origins_of(OPERATION), fit=FIT)
    one = slips(1, 0.5, 0.5, seed=8, background="motion", first_stamp=7000)
    result = refresh(current, events + one, 2, operation_only)  # one operation event to train on
    assert result.outcome is RefreshOutcome.REFUSED_DATA and "at least 5" in result.reason


def test_a_warm_start_begins_at_the_previous_weights_and_reaches_the_cold_fit_in_a_fifth_of_the_epochs(collected):
    events, current = collected
    new = slips(20, 0.9, 1.3, seed=2, background="motion", first_stamp=1000)
    selection = select_events(events + new, "PLA", MU_S)
    v, a = selection.speeds, selection.alphas
    start = train_alpha(v, a, "pla", "PLA", MU_S, epochs=1, learning_rate=1e-12, initial=current.trained)
    grid = np.linspace(0.0, 0.9, 91)
    np.testing.assert_allclose(start.network()(grid)[0], current.trained.network()(grid)[0], atol=1e-8)
    cold = train_alpha(v, a, "pla", "PLA", MU_S, epochs=1500)
    warm = train_alpha(v, a, "pla", "PLA", MU_S, epochs=300, initial=current.trained)
    grid = np.linspace(0.15, 1.3, 116)
    for model in (cold, warm):
        assert np.sqrt(np.mean((model.network()(grid)[0] - law(grid)) ** 2)) <= 0.02
    assert np.max(np.abs(warm.network()(grid)[0] - cold.network()(grid)[0])) <= 0.04


def test_events_keep_their_origin_in_the_log_and_old_lines_read_as_collection(tmp_path):
    path = tmp_path / "slip_events.jsonl"
    log = SlipLog(path)
    collection, operation = slips(1, 0.5, 0.5, seed=9)[0], slips(1, 0.5, 0.5, seed=9, background="motion")[0]
    log.append(collection)
    log.append(operation)
    old = {
        k: v for k, v in json.loads(path.read_text().splitlines()[0]).items() if k not in ("background", "confidence")
    }
    with open(path, "a") as stream:
        stream.write(json.dumps(old) + "\n")
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert [line.get("background") for line in lines] == ["rehearsed", "motion", None]
    read, torn = SlipLog.read(path)
    assert torn == 0 and [e.origin for e in read] == [COLLECTION, OPERATION, COLLECTION]
    assert read[2].background == "rehearsed" and read[2].confidence is None and read[0].confidence == 0.9
    selection = select_events(read, "PLA", MU_S)
    assert (selection.operation, selection.collection) == (1, 2)
    assert len(select_events(read, "PLA", MU_S, origins=origins_of(OPERATION)).events) == 1


@pytest.mark.parametrize(("field", "value"), [("background", "studio"), ("confidence", 1.5), ("confidence", np.nan)])
def test_an_unknown_background_or_a_confidence_outside_0_1_is_refused(field, value):
    import dataclasses

    event = dataclasses.replace(slips(1, 0.5, 0.5, seed=10)[0], **{field: value})
    with pytest.raises(ValueError, match=field):
        check_slip(event)


def test_a_saved_model_keeps_the_log_count_it_was_trained_at_and_an_older_file_reads_as_unknown(collected, tmp_path):
    import torch

    from tray_transport.learning.alpha_model import load_alpha

    _, current = collected
    loaded = load_alpha(current.trained.save(tmp_path / "pla_v1.pt"))
    assert loaded.info.events_in_log == 30 and loaded.info == current.trained.info
    payload = torch.load(tmp_path / "pla_v1.pt", weights_only=True)
    del payload["info"]["events_in_log"]  # as a model saved before the refresh existed
    torch.save(payload, tmp_path / "old_v1.pt")
    assert load_alpha(tmp_path / "old_v1.pt").info.events_in_log is None
