"""The demo's online rounds (apps/online_rounds): which model a configuration gets, a round's summary,
when the rounds stop, and the report's section, on made-up transports whose means follow by hand
(no ROS)."""

import pytest

from tray_transport.apps.demo_protocol import CAPPED_AT, DemoProtocol, online_round_lines, plot_online_rounds
from tray_transport.apps.online_rounds import OnlineRounds, mean_displacement, model_for, should_stop, summarise_round
from tray_transport.resources import CONFIG_DIR

TRAINING = {"learned_pla": "PLA", "learned_glass": "glass"}


def transport(configuration, displacements, duration=1.2, fell=None, slid=True, heard=True, version=2):
    return {
        "round": 1,
        "configuration": configuration,
        "method": "learned_glass",
        "model_version": version,
        "execution": 0,
        "duration_s": duration,
        "planning_time_s": 0.5,
        "displacement_mm": displacements,
        "fell_off": fell or [False] * len(displacements),
        "slid": slid,
        "hearing": {"heard": heard},
    }


def test_a_configuration_gets_its_own_materials_model_else_the_most_conservative():
    assert model_for("PLA", TRAINING) == "learned_pla"
    assert model_for("glass", TRAINING) == "learned_glass"
    assert model_for("aluminium", TRAINING) == CAPPED_AT == "learned_glass"


def test_a_rounds_summary_is_the_mean_over_executions_and_objects_against_the_oracle():
    runs = [
        transport("coin_x4", [1.0, 2.0, 3.0, 4.0], duration=1.0),
        transport("coin_x4", [0.0, 0.0, 0.0, 2.0], duration=1.0, fell=[False, False, False, True], heard=False),
        transport("cube_x1", [0.5], duration=1.5, slid=False, version=3),
    ]
    summary = summarise_round(runs, {"coin_x4": {"duration_s": 0.8}})
    coin, cube = summary["coin_x4"], summary["cube_x1"]
    assert coin["displacement_mm"] == pytest.approx(12.0 / 8)
    assert coin["falls"] == 1 and coin["executions"] == 2 and coin["slid"] == 2 and coin["heard"] == 1
    assert coin["duration_ratio"] == pytest.approx(1.25)
    assert cube["duration_ratio"] is None and cube["model_version"] == 3 and cube["slid"] == 0
    assert mean_displacement(summary) == pytest.approx((1.5 + 0.5) / 2)


@pytest.mark.parametrize(
    ("means", "stops"),
    [
        ([5.0], False),  # one round: nothing to compare with
        ([5.0, 2.0], False),  # improved by 3 mm
        ([5.0, 4.97], True),  # by less than 0.05 mm
        ([5.0, 6.0], True),  # worse
        ([5.0, 2.0, 1.0], True),  # the budget of 3
    ],
)
def test_the_rounds_stop_when_displacement_stops_improving_or_the_budget_is_spent(means, stops):
    assert should_stop(means, budget=3, improvement_mm=0.05) is stops


def test_the_settings_come_from_demo_yaml_and_quick_keeps_a_short_version():
    full, quick = OnlineRounds.load(CONFIG_DIR / "demo.yaml"), OnlineRounds.load(CONFIG_DIR / "demo.yaml", quick=True)
    assert full.rounds >= 3 and full.executions >= 1
    assert quick.rounds <= full.rounds and quick.executions <= full.executions
    assert quick.improvement_mm == full.improvement_mm


def test_the_report_has_a_row_per_round_and_the_convergence_plot(tmp_path):
    protocol = DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=True)
    model = {
        "version": 4,
        "samples": 30,
        "published_rmse_to_transport_speed": 0.04,
        "published_max_above_alpha_true": -0.01,
        "speeds": [0.0, 0.8, 1.6],
        "alphas": [1.0, 0.7, 0.3],
    }
    rounds = [
        {
            "round": k,
            "configurations": summarise_round(
                [transport("cube_x1", [d]), transport("glass_small_x4", [d, d, d, d])], {"cube_x1": {"duration_s": 1.0}}
            ),
            "mean_displacement_mm": d,
            "models_after": {"learned_pla": model, "learned_glass": dict(model, version=k)},
            "slip_events_heard": 7,
            "wall_time_s": 30.0,
        }
        for k, d in ((1, 0.5), (2, 0.2))
    ]
    lines = online_round_lines(protocol.configurations, rounds, {"cube_x1": {"duration_s": 1.0}})
    table = [line for line in lines if line.startswith("| 1 |") or line.startswith("| 2 |")]
    assert len(table) == 2 + 4  # a row per round, then a row per round and model
    assert "0.50 / 0 / 1.200" in table[0] and "| 0.200 | 7 |" in table[1]
    plot_online_rounds(rounds, protocol, tmp_path)
    assert (tmp_path / "online_rounds.png").stat().st_size > 10_000
