"""The streaming slip detector on synthetic executions whose every sound is known (tests/synthetic.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hearing import synthetic
from tray_transport.hearing.detector_settings import DetectorSettings, GainEstimate
from tray_transport.hearing.onset_location import full_demand_bins, withstood

FS = 44100


@pytest.fixture(scope="module")
def calibration():
    return synthetic.calibration(FS)


@pytest.fixture(scope="module")
def calibration48():
    return synthetic.calibration(48000)


def run(calibration, states, audio, audio_start, sample_rate=FS, chunk=1024, gain_prior=GainEstimate()):
    detector = calibration.detector(states, sample_rate, int(round(-audio_start * sample_rate)), gain_prior)
    for begin in range(0, len(audio), chunk):
        if detector.feed(begin, audio[begin : begin + chunk]) is not None:
            break
    detector.finish()
    return detector


def heard_without(calibration, states, audio, audio_start, **changes):
    """The event heard with `changes` to the calibration's detector settings (a check turned off), all at once."""
    import dataclasses

    settings = dataclasses.replace(calibration.settings, **changes)
    detector = calibration.detector(states, FS, int(round(-audio_start * FS)), settings=settings)
    detector.feed(0, audio)
    return detector.event


def demand_through(knots, ratios):
    """The demand ratio of a 1 s motion, interpolated through (knots s, ratios), 0 outside the motion."""
    return lambda times: np.where((times >= 0) & (times <= 1.0), np.interp(times, knots, ratios), 0.0)


def friction_noise_under(ratio, seed, onset, duration):
    """(states, audio, audio_start): the 1 s motion with that demand and friction noise at 0 dB from `onset`."""
    states = synthetic.states(1.0, 0.8, ratio=ratio)
    audio, start = synthetic.background(states, FS, seed=seed)
    return states, synthetic.add_slide(audio, start, FS, onset, duration, sbr_db=0.0, seed=seed, states_=states), start


def test_a_sustained_slide_is_heard_at_its_onset_with_the_objects_demand(calibration):
    states = synthetic.states(1.0, 0.8, ratio=lambda t: np.clip(t, 0, None) * 1.2)  # ratio grows with time
    audio, start = synthetic.background(states, FS, seed=1)
    onset = 0.5
    audio = synthetic.add_slide(audio, start, FS, onset, 0.3, sbr_db=3.0, seed=1, states_=states)
    detector = run(calibration, states, audio, start)
    event = detector.event
    assert event is not None, detector.rejected
    assert abs(event.onset_s - onset) <= 0.008
    # alpha is the object's demand ratio at the onset: 1.2 t there.
    assert event.alpha == pytest.approx(1.2 * event.onset_s, abs=1e-9)
    assert event.object_name == "cube" and event.demand_ratios == {"cube": event.alpha}
    assert 0.0 < event.confidence <= 1.0
    assert event.speed == pytest.approx(0.8 * np.sin(np.pi * event.onset_s / 1.0), rel=0.02)


def test_nothing_is_heard_in_object_free_audio(calibration):
    for seed in range(3):
        states = synthetic.states(1.0, 0.9)
        audio, start = synthetic.background(states, FS, seed=50 + seed)
        assert run(calibration, states, audio, start).event is None


def test_the_gate_refuses_a_slide_where_the_motion_demands_little_friction(calibration):
    states = synthetic.states(1.0, 0.8, ratio=0.1)  # below the gate everywhere
    audio, start = synthetic.background(states, FS, seed=2)
    audio = synthetic.add_slide(audio, start, FS, 0.5, 0.3, sbr_db=6.0, seed=2, states_=states)
    detector = run(calibration, states, audio, start)
    assert detector.event is None
    assert any(why.startswith("gate") for _, why in detector.rejected)
    # The same audio with the demand high enough is heard: the gate, not the audio, refused it.
    heard = run(calibration, synthetic.states(1.0, 0.8, ratio=0.8), audio, start)
    assert heard.event is not None and abs(heard.event.onset_s - 0.5) <= 0.008


def test_a_knock_is_not_a_slide(calibration):

    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=3)
    short = synthetic.add_knock(audio, start, FS, 0.45, peak=40 * synthetic.BASE, seed=3)
    assert run(calibration, states, short, start).event is None  # its few bins of evidence are capped
    ringing = synthetic.add_knock(audio, start, FS, 0.45, peak=100 * synthetic.BASE, seed=3, decay=0.02)
    detector = run(calibration, states, ringing, start)
    assert detector.event is None
    assert any(why.startswith(("impulsive", "not sustained", "decaying", "broadband")) for _, why in detector.rejected)
    # Without those checks the ringing knock would have been taken for a slide.
    bare = heard_without(
        calibration,
        states,
        ringing,
        start,
        max_impulsiveness=1.0,
        max_decay_db=100.0,
        confirm_s=0.0,
        persist_s=0.0,
        min_confirm_s=0.0,
        max_reference_z=1e3,
    )
    assert bare is not None and abs(bare.onset_s - 0.45) < 0.01


def test_a_burst_that_stops_while_the_motion_still_drives_a_slide_is_not_a_slide(calibration):

    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=4)
    burst = synthetic.add_burst(audio, start, FS, 0.4, 0.04, rms=4 * synthetic.BASE, seed=4)
    detector = run(calibration, states, burst, start)
    assert detector.event is None
    assert any(why.startswith(("not sustained", "broadband")) for _, why in detector.rejected)
    # Without the confirmation, the reference band and the persistence it would have been taken for a slide.
    bare = heard_without(
        calibration, states, burst, start, confirm_s=0.0, min_confirm_s=0.0, max_reference_z=1e3, persist_s=0.0
    )
    assert bare is not None and abs(bare.onset_s - 0.4) < 0.01


def test_friction_noise_that_stops_while_the_demand_stays_is_not_a_slide(calibration):
    """100 ms of friction-like noise (a slide's own spectrum, past the 30 ms confirmation) that stops while the
    motion still demands 0.9 of the friction: a slide the motion drives would go on, so it is rejected at
    persist_s; without that check it would have been taken for one. The same noise that goes on is heard."""

    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=8)
    stopped = synthetic.add_slide(audio, start, FS, 0.3, 0.1, sbr_db=0.0, seed=8, states_=states)
    detector = run(calibration, states, stopped, start)
    assert detector.event is None
    assert any(why.startswith("stopped") for _, why in detector.rejected)
    bare = heard_without(calibration, states, stopped, start, persist_s=0.0)
    assert bare is not None and abs(bare.onset_s - 0.3) < 0.01
    going_on = run(calibration, states, synthetic.add_slide(audio, start, FS, 0.3, 0.5, 0.0, 8, states), start)
    assert going_on.event is not None and abs(going_on.event.onset_s - 0.3) < 0.01
    assert going_on.event.decided_s >= going_on.event.onset_s + calibration.settings.persist_s - 0.01
    assert going_on.event.persistence >= calibration.settings.persist_fraction


def test_friction_noise_that_stops_as_the_demand_falls_by_a_third_is_not_a_slide(calibration):
    """The same 100 ms of noise while the demand falls from 0.9 to 0.6 within 60 ms of its start and stays:
    a slide stops only after the demand has fallen below the kinetic friction (mu_k / mu_s, 0.8 in the
    simulator, lower for other pairs; the detector assumes no less than kinetic_fraction) and its sliding
    speed has been braked away, so the persistence is still asked there. With the confirmation ended at
    0.8 of the onset's demand (the old setting) the noise was taken for a slide."""

    states, stopped, start = friction_noise_under(
        demand_through([0.0, 0.3, 0.36, 1.0], [0.9, 0.9, 0.6, 0.6]), 8, 0.3, 0.1
    )
    detector = run(calibration, states, stopped, start)
    assert detector.event is None
    assert any(why.startswith("stopped") for _, why in detector.rejected)
    ended_early = heard_without(calibration, states, stopped, start, kinetic_fraction=0.8)
    assert ended_early is not None and abs(ended_early.onset_s - 0.3) < 0.01


def test_withstood_is_the_closed_form_of_alpha_non_increasing_in_speed():
    """Held at (r', v') earlier: no first slide at r <= r' / (1 + margin) and v <= v'; at a higher speed or a
    higher ratio it may start; a lifted object (+inf) never counts as held."""
    ratios = np.array([[0.9, np.inf], [0.6, 0.5]])
    speeds = np.array([[0.5, 0.5], [0.4, 0.4]])
    assert withstood(ratios, speeds, 0, 0, 1, 0.05).tolist() == [True, False]
    faster = speeds.copy()
    faster[1] = 0.6
    assert not withstood(ratios, faster, 0, 0, 1, 0.05).any()
    higher = ratios.copy()
    higher[1, 0] = 0.88  # 0.9 < 1.05 * 0.88
    assert not withstood(higher, speeds, 0, 0, 1, 0.05)[0]
    assert not withstood(ratios, speeds, 1, 0, 1, 0.05).any()  # no earlier bins


def test_a_slide_where_the_object_held_at_more_demand_and_speed_is_not_heard(calibration):
    """Friction noise in the slowing half of a motion whose demand fell from 0.9: the object held at 0.9 and
    a higher speed before, so (alpha non-increasing in speed) it cannot start to slide at 0.65; without the
    check it would have been heard."""

    states, late, start = friction_noise_under(demand_through([0.0, 0.4, 1.0], [0.9, 0.9, 0.5]), 9, 0.75, 0.25)
    detector = run(calibration, states, late, start)
    assert detector.event is None
    assert any(why.startswith("withstood") for _, why in detector.rejected)
    bare = heard_without(calibration, states, late, start, withstood_margin=100.0)
    assert bare is not None and abs(bare.onset_s - 0.75) < 0.02


def test_the_latest_breakaway_is_the_first_bin_at_full_demand():
    """alpha <= 1: an object slid by the first bin where its demand ratio reached 1; lifted (+inf) counts, an
    object that never reached it before the onset gives -1."""
    ratios = np.array([[0.5, 0.2, 0.1], [1.0, 0.4, 0.2], [1.3, np.inf, 0.3], [0.2, 0.1, 1.5]])
    assert full_demand_bins(ratios, 0, 3).tolist() == [1, 2, -1]
    assert full_demand_bins(ratios, 2, 4).tolist() == [2, 2, 3]
    assert full_demand_bins(ratios, 0, 1).tolist() == [-1, -1, -1]


def test_noise_long_after_the_demand_exceeded_mu_s_is_not_a_breakaway(calibration):
    """The demand reaches mu_s at 0.5 s and rises on; friction-like noise from 0.75 s with nothing before
    it cannot be the object's first slide (it would have slid by 0.5 s): rejected as late, while with the
    check's tolerance past it the same audio is heard."""
    states, audio, start = friction_noise_under(demand_through([0.0, 1.0], [0.5, 1.5]), 12, 0.75, 0.25)
    detector = run(calibration, states, audio, start)
    assert detector.event is None
    assert any(why.startswith("late") for _, why in detector.rejected)
    assert heard_without(calibration, states, audio, start, late_tolerance_s=0.5) is not None


def test_a_slide_confirmed_after_full_demand_is_moved_back_to_it(calibration):
    """A faint slide from 0.5 s, where the demand reaches mu_s, that grows loud at 0.62 s: the CUSUM confirms
    it late, the evidence since 0.5 s says it sounded, so its onset is the latest breakaway the physics
    allows (0.5 s, alpha 1), not the late rise."""
    states = synthetic.states(1.0, 0.8, ratio=demand_through([0.0, 1.0], [0.5, 1.5]))
    audio, start = synthetic.background(states, FS, seed=13)
    audio = synthetic.add_slide(audio, start, FS, 0.5, 0.12, sbr_db=-6.0, seed=13, states_=states)
    audio = synthetic.add_slide(audio, start, FS, 0.62, 0.3, sbr_db=3.0, seed=14, states_=states)
    event = run(calibration, states, audio, start).event
    assert event is not None and abs(event.onset_s - 0.5) <= 0.0021
    assert event.alpha == pytest.approx(1.0, abs=0.01)
    assert heard_without(calibration, states, audio, start, late_evidence=10.0) is None


def test_a_gain_change_does_not_move_the_score(calibration):
    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=5)
    audio = synthetic.add_slide(audio, start, FS, 0.6, 0.3, sbr_db=0.0, seed=5, states_=states)
    plain = run(calibration, states, audio, start)
    louder = run(calibration, states, audio * 10 ** (3 / 20), start)
    quieter = run(calibration, states, audio * 10 ** (-3 / 20), start)
    assert plain.event is not None
    for other, gain in ((louder, 3.0), (quieter, -3.0)):
        heard = ~np.isnan(plain.scorer.record.evidence)
        np.testing.assert_allclose(other.scorer.record.evidence[heard], plain.scorer.record.evidence[heard], atol=1e-9)
        np.testing.assert_allclose(
            other.scorer.record.gain_db[heard] - plain.scorer.record.gain_db[heard], gain, atol=1e-9
        )
        assert other.event.onset_s == plain.event.onset_s and other.event.alpha == plain.event.alpha


def test_a_gain_change_without_tracking_would_move_it(calibration):
    """The regression the tracker exists for: with level tracking off the +3 dB audio scores higher."""
    import dataclasses

    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=6)
    untracked = dataclasses.replace(
        calibration.settings, tracking_quiet_s=0.0, tracking_open_s=0.0, max_reference_z=1e3
    )
    plain = calibration.detector(states, FS, int(round(-start * FS)), settings=untracked)
    louder = calibration.detector(states, FS, int(round(-start * FS)), settings=untracked)
    plain.feed(0, audio)
    louder.feed(0, audio * 10 ** (3 / 20))
    assert plain.event is None
    assert louder.event is not None  # without tracking, +3 dB of gain is heard as a slide


def test_a_sustained_broadband_burst_is_told_from_a_slide_by_the_band_below(calibration):
    """A burst as long as a slide passes the confirmation; its noise below the sliding band gives it away."""
    import dataclasses

    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=9)
    burst = synthetic.add_burst(audio, start, FS, 0.4, 0.3, rms=4 * synthetic.BASE, seed=9)
    detector = run(calibration, states, burst, start)
    assert detector.event is None
    assert any(why.startswith("broadband") for _, why in detector.rejected)
    blind = dataclasses.replace(calibration.settings, max_reference_z=1e3)
    unchecked = calibration.detector(states, FS, int(round(-start * FS)), settings=blind)
    unchecked.feed(0, burst)
    assert unchecked.event is not None and abs(unchecked.event.onset_s - 0.4) < 0.01
    # The same level of friction noise (above 1 kHz) for as long is a slide.
    slide = synthetic.add_slide(audio, start, FS, 0.4, 0.3, sbr_db=6.0, seed=9, states_=states)
    heard = run(calibration, states, slide, start)
    assert heard.event is not None and abs(heard.event.onset_s - 0.4) < 0.01


def test_chunk_size_does_not_change_what_is_heard(calibration):
    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, FS, seed=7)
    audio = synthetic.add_slide(audio, start, FS, 0.55, 0.3, sbr_db=0.0, seed=7, states_=states)
    events = [run(calibration, states, audio, start, chunk=chunk).event for chunk in (1024, 333, 4096)]
    assert events[0] is not None
    assert all(e.onset_s == events[0].onset_s and e.alpha == events[0].alpha for e in events)


def test_it_works_at_48_khz(calibration48):
    states = synthetic.states(1.0, 0.8, ratio=0.9)
    audio, start = synthetic.background(states, 48000, seed=8)
    audio = synthetic.add_slide(audio, start, 48000, 0.5, 0.3, sbr_db=3.0, seed=8, states_=states)
    event = run(calibration48, states, audio, start, sample_rate=48000).event
    assert event is not None and abs(event.onset_s - 0.5) <= 0.008


def test_a_calibration_at_44_1_khz_scores_48_khz_audio_alike(calibration):
    """Band powers do not depend on the sample rate: the same white noise scores the same at either rate."""
    states = synthetic.states(1.0, 0.8, ratio=0.9)
    evidence = []
    for rate in (44100, 48000):
        audio, start = synthetic.background(states, rate, seed=9)
        detector = run(calibration, states, audio, start, sample_rate=rate)
        assert detector.event is None
        evidence.append(np.nanmean(detector.scorer.record.evidence[states.times > 0]))
    assert abs(evidence[0] - evidence[1]) < 0.3


def test_the_session_gain_estimate_weighs_executions_by_their_tracked_bins():
    merged = GainEstimate(1.0, 100.0).merged(GainEstimate(3.0, 300.0), keep=1.0)
    assert merged.gain_db == pytest.approx(2.5) and merged.bins == pytest.approx(400.0)
    # An execution that tracked nothing leaves the estimate, its weight discounted by `keep`.
    assert GainEstimate(1.0, 10.0).merged(GainEstimate(0.0, 0.0), keep=0.9) == GainEstimate(1.0, 9.0)


def test_settings_are_range_checked():
    with pytest.raises(ValueError, match="gate_ratio"):
        DetectorSettings(gate_ratio=-1.0)
    with pytest.raises(ValueError, match="onset_method"):
        DetectorSettings(onset_method="guess")
    with pytest.raises(ValueError, match="cusum_drift"):
        DetectorSettings(cusum_drift=float("nan"))
