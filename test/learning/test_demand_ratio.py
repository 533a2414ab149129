"""alpha of a heard slip from the motion: the vibration law's reading of the specific force at the tray origin
(s = g), so that a slip on a tilted tray (the planner's arcs) is not trained on ||a|| / (mu_s g), and never
above the sliding object's own demand ratio (the detector's)."""

import math

import numpy as np
import pytest

from tray_transport.learning.event_log import LoggedSlip, check_slip, demand_ratio
from tray_transport.physics.tray_motion import specific_force_split

G = 9.81


def event(**fields) -> LoggedSlip:
    values = dict(
        stamp_ns=1, onset_ns=1, object_name="g", material="glass", mu_s=0.17, speed=1.0, acceleration=3.0, alpha=1.8
    )
    values.update(fields)
    return LoggedSlip(score=5.0, **values)


def test_a_level_tray_gives_the_papers_alpha():
    s, t = specific_force_split(np.array([0.0, 0.0, 1.0]), np.array([1.2, -0.5, 0.0]), G)
    assert s == pytest.approx(G) and t == pytest.approx(1.3)


def test_a_tray_tilted_into_its_acceleration_feels_no_tangential_force():
    """Accelerating at a along x, tilted so that its normal lies along f = (a, 0, g): ||t|| = 0."""
    a = 4.0
    normal = np.array([a, 0.0, G]) / math.hypot(a, G)
    s, t = specific_force_split(normal, np.array([a, 0.0, 0.0]), G)
    assert s == pytest.approx(math.hypot(a, G)) and t == pytest.approx(0.0, abs=1e-12)


def test_the_tilt_angle_splits_the_force_by_its_sine_and_cosine():
    theta, a = 0.2, 3.0  # tray normal tilted by theta about y, towards +x
    normal = np.array([math.sin(theta), 0.0, math.cos(theta)])
    s, t = specific_force_split(normal, np.array([a, 0.0, 0.0]), G)
    assert s == pytest.approx(a * math.sin(theta) + G * math.cos(theta))
    assert t == pytest.approx(abs(a * math.cos(theta) - G * math.sin(theta)))


def test_demand_ratio_is_the_vibration_amplitude_over_g_off_the_split_never_above_the_objects_ratio():
    """A slip at ||t|| = mu_s (s - A_z), heard with the object's demand ratio ||t|| / (mu_s s) = 1 - A_z / s:
    alpha = 1 - A_z / g (the law, s = g) where the tray rises or is level; where it sinks (s < g) the
    object's ratio, which is lower: the planner's cone (||t|| <= alpha mu_s s) allowed the demand that slid
    at any alpha above it."""
    mu_s, amplitude = 0.17, 0.35 * 1.2**1.5 * G  # the mock's A_z at 1.2 m/s
    law = 1.0 - 0.35 * 1.2**1.5
    for s in (0.9 * G, G, 1.5 * G):
        ratio = 1.0 - amplitude / s
        slid = event(normal_force=s, tangential_force=mu_s * (s - amplitude), alpha=ratio)
        assert demand_ratio(slid, mu_s, G) == pytest.approx(min(law, ratio))
        assert demand_ratio(slid, mu_s, G) <= law + 1e-12
    sinking = event(
        normal_force=0.5 * G, tangential_force=mu_s * (0.5 * G - amplitude), alpha=1.0 - amplitude / (0.5 * G)
    )
    assert demand_ratio(sinking, mu_s, G) == pytest.approx(1.0 - 2.0 * amplitude / G)
    assert 1.0 - 2.0 * amplitude / G < law
    level = event(normal_force=G, tangential_force=1.19)
    assert demand_ratio(level, mu_s, G) == pytest.approx(1.19 / (mu_s * G))  # s = g: the paper's alpha
    assert demand_ratio(event(), mu_s, G) == pytest.approx(3.0 / (mu_s * G))  # no joint state: a level tray


def test_the_objects_ratio_is_rescaled_to_the_models_mu_s():
    """The detector's ratio was computed with the event's mu_s (0.21); for a model of mu_s 0.25 the same
    demand is a ratio 0.21 / 0.25 of it."""
    heard = event(mu_s=0.21, alpha=0.40, normal_force=G, tangential_force=0.9 * 0.21 * G)  # at s = g: 0.9
    assert demand_ratio(heard, 0.21, G) == pytest.approx(0.40)
    assert demand_ratio(heard, 0.25, G) == pytest.approx(0.40 * 0.21 / 0.25)


def test_check_slip_refuses_a_split_that_cannot_be_trained_on():
    check_slip(event(normal_force=10.0, tangential_force=1.0))
    check_slip(event())
    for bad in (dict(normal_force=-1.0, tangential_force=1.0), dict(normal_force=10.0, tangential_force=0.0)):
        with pytest.raises(ValueError, match="_force"):
            check_slip(event(**bad))
    with pytest.raises(ValueError, match="both"):
        check_slip(event(normal_force=10.0))
