"""`tray-transport demo --quick` end to end: the paper's evaluation reproduced in simulation.

The whole suite in separate processes on loopback DDS; the outcome is checked against what
the simulated physics must give (issue: main job): unconstrained transports drop objects,
Coulomb keeps them on the tray, both learned models lower the mean displacement against
Coulomb at longer durations, and AS-Coulomb displaces more than Learned-Glass at the same
duration.
"""

import json
import subprocess
import sys
import time

import pytest


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    wall_start_ns = time.time_ns()
    run = subprocess.run(
        [sys.executable, "-m", "tray_transport.apps.cli", "demo", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=1500,
    )
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    return out, json.loads((out / "results.json").read_text()), run.stdout, (wall_start_ns, time.time_ns())


def cells(results):
    from tray_transport.apps.demo_protocol import summarise

    return summarise(results["transports"])


def test_measured_mu_s_is_the_first_tilt_past_the_true_one(demo):
    _, results, *_ = demo
    import math

    from tray_transport.apps.demo_protocol import DemoProtocol
    from tray_transport.resources import CONFIG_DIR

    protocol = DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=True)
    for material, measured in results["mu_s"].items():
        true = protocol.materials[material]
        assert math.atan(true) < math.atan(measured) <= math.atan(true) + protocol.tilt_step + 1e-9


def test_unconstrained_drops_and_coulomb_keeps_the_objects(demo):
    _, results, *_ = demo
    assert not results["planning_failures"], results["planning_failures"]
    for configuration, methods in cells(results).items():
        assert methods["none"]["falls"] > 0, configuration
        assert methods["coulomb"]["falls"] == 0, configuration


def test_learned_models_displace_less_than_coulomb_and_take_longer(demo):
    _, results, *_ = demo
    table = cells(results)
    for learned in ("learned_pla", "learned_glass"):
        for configuration, methods in table.items():
            coulomb = methods["coulomb"]
            assert methods[learned]["mean_displacement_mm"] < coulomb["mean_displacement_mm"], (configuration, learned)
            # Never faster; a slightly lower friction can also be met at the same t_step by another
            # shape of the motion (the search resolves 50 us per step), so equal is allowed here ...
            assert methods[learned]["duration_s"] >= coulomb["duration_s"] - 1e-9, (configuration, learned)
        # ... and longer on average over the configurations, as in the paper (+12.6 %, +27.0 %).
        mean = {m: sum(methods[m]["duration_s"] for methods in table.values()) for m in ("coulomb", learned)}
        assert mean[learned] > mean["coulomb"], learned


def test_as_coulomb_displaces_more_than_learned_glass_at_the_same_duration(demo):
    _, results, *_ = demo
    for methods in cells(results).values():
        assert methods["as_coulomb"]["duration_s"] == pytest.approx(methods["learned_glass"]["duration_s"], abs=1e-6)
        assert methods["as_coulomb"]["mean_displacement_mm"] > methods["learned_glass"]["mean_displacement_mm"]


def test_report_has_both_tables_beside_the_paper_and_the_plots(demo):
    out, _, stdout, _ = demo
    report = (out / "report.md").read_text()
    for heading in ("Table I", "Table II", "Against Coulomb", "Planning time"):
        assert heading in report
    assert "/ 18.3" in report  # the paper's Coulomb cube displacement beside ours
    assert (out / "displacement.png").stat().st_size > 10_000 and (out / "durations.png").stat().st_size > 10_000
    steps = ("1. measuring mu_s", "2. collecting", "3. training", "4. transports", "5. online rounds", "6. report")
    for step in steps:
        assert step in stdout  # progress is shown while it runs


def test_every_timing_has_the_machine_beside_it(demo):
    """Planning and wall times carry the CPU count and the load average at their start and end."""
    import os

    _, results, *_ = demo
    contexts = [results["machine"], results["collection"]["machine"]]
    assert list(results["phases"]) == [
        "start-up and tilt test",
        "collection",
        "training",
        "transports",
        "online rounds",
    ]
    for phase in results["phases"].values():
        assert phase["wall_time_s"] > 0
        contexts.append(phase["machine"])
    assert sum(phase["wall_time_s"] for phase in results["phases"].values()) <= results["wall_time_s"] + 0.5
    for transport in results["transports"]:
        assert transport["planning_time_s"] > 0
        contexts.append(transport["planning_machine"])
    for context in contexts:
        assert context["cpus"] == os.cpu_count()
        for key in ("loadavg_1_5_15_at_start", "loadavg_1_5_15_at_end"):
            assert len(context[key]) == 3 and all(x >= 0.0 for x in context[key]), context


def test_report_shows_the_load_with_the_planning_times(demo):
    import os

    out, results, *_ = demo
    report = (out / "report.md").read_text()
    assert f"Wall time {results['wall_time_s']:.0f} s on {os.cpu_count()} CPUs, load average" in report
    first = results["transports"][0]
    load = first["planning_machine"]["loadavg_1_5_15_at_end"][0]
    assert f"{first['planning_time_s']:.3f} (load {load:.1f})" in report


def test_online_rounds_run_the_loop_and_keep_every_object_on_the_tray(demo):
    """Rounds of every configuration with the online refresh live: each planned with a published version of
    its material's model, no object falls, each configuration displaces less than under Coulomb, the models
    in force never claim more than alpha_true + 0.03 up to transport speed, and the report shows it."""
    from tray_transport.apps.online_rounds import OnlineRounds
    from tray_transport.resources import CONFIG_DIR

    out, results, *_ = demo
    budget = OnlineRounds.load(CONFIG_DIR / "demo.yaml", quick=True).rounds
    rounds, table = results["online_rounds"], cells(results)
    assert 1 <= len(rounds) <= budget and [r["round"] for r in rounds] == list(range(1, len(rounds) + 1))
    for entry in rounds:
        assert set(entry["configurations"]) == set(table)
        for name, cell in entry["configurations"].items():
            assert cell["model_version"] >= 1 and cell["falls"] == 0, (entry["round"], name, cell)
            assert cell["displacement_mm"] < table[name]["coulomb"]["mean_displacement_mm"], (entry["round"], name)
            assert cell["duration_s"] > 0 and cell["duration_ratio"] == pytest.approx(
                cell["duration_s"] / results["oracle"][name]["duration_s"]
            )
        for name, model in entry["models_after"].items():
            assert model["version"] >= 1 and model["published_max_above_alpha_true"] <= 0.03, (entry["round"], name)
    assert "## Online rounds" in (out / "report.md").read_text()
    assert (out / "online_rounds.png").stat().st_size > 10_000


def test_models_learned_from_heard_slips_match_the_simulators_alpha(demo):
    """The MLP near alpha_true over the heard speeds (the arcs' slips, 1-1.6 m/s, are upper bounds: heard
    where the demand rose past the threshold, by up to ~0.1), and the alpha the planner gets never above
    alpha_true by more than 0.03 (the issue's bound) at the speeds transports reach."""
    _, results, *_ = demo
    for name, model in results["models"].items():
        assert model["samples"] >= 5, name
        assert model["speed_range_m_s"][1] > 1.0, (name, model)  # the arcs reach transport speeds
        assert model["rmse_vs_alpha_true"] <= 0.12, (name, model)
        assert model["published_max_above_alpha_true"] <= 0.03, (name, model)


def test_every_transport_is_listened_to_beside_the_simulators_truth(demo):
    """Each transport's record says what the detector heard and whether the simulator says it slid; the mock's
    true onset lies inside the transport's window wherever an object fell (an object cannot fall without
    sliding), and the summary in results.json and the report counts exactly those records."""
    from tray_transport.apps.demo_protocol import HEARD_AFTER_END_S, hearing_summary, transport_slid

    out, results, *_ = demo
    transports = results["transports"]
    for t in transports:
        assert t["slid"] == transport_slid(t)
        hearing = t["hearing"]
        assert hearing["heard"] == (hearing["events"] > 0) == (hearing["onset_s"] is not None)
        if any(t["fell_off"]):
            assert 0.0 <= hearing["true_onset_s"] <= t["duration_s"] + HEARD_AFTER_END_S, t
        if hearing["heard"]:
            assert 0.0 <= hearing["onset_s"] <= t["duration_s"] + HEARD_AFTER_END_S, t
    assert any(t["slid"] for t in transports) and not all(t["slid"] for t in transports)
    assert results["hearing"] == hearing_summary(transports)
    assert sum(cell["transports"] for cell in results["hearing"].values()) == len(transports)
    assert "## Slips heard during the transports" in (out / "report.md").read_text()


def test_every_transport_has_a_bag_that_replays_it(demo):
    """Evaluation and rounds alike: the executed trajectory, the arm, the audio, TF and the description, the
    model in force, and the truth of the simulator (its final displacement as the record says) with the events
    the detector heard, all logged at the wall clock of the run."""
    from tray_transport.apps.demo_protocol import METHODS
    from tray_transport.data.recording import read_bag

    out, results, _, (wall_start_ns, wall_end_ns) = demo
    transports = results["transports"] + [t for r in results["online_rounds"] for t in r["transports"]]
    bags = {t["bag"] for t in transports}
    assert len(bags) == len(transports)  # one each
    for t in transports[:: max(1, len(transports) // 12)]:
        by_topic = {}
        for topic, log_ns, message in read_bag(out / t["bag"]):
            by_topic.setdefault(topic, []).append(message)
            assert wall_start_ns <= log_ns <= wall_end_ns, (t["bag"], topic)  # not the simulated clock's 1970
        (trajectory,) = by_topic["/scaled_joint_trajectory_controller/joint_trajectory"]
        end = trajectory.points[-1].time_from_start
        assert end.sec + end.nanosec * 1e-9 == pytest.approx(t["duration_s"], abs=1e-6)
        for topic in ("/joint_states", "/audio/contact_mic", "/tf", "/tf_static", "/robot_description"):
            assert topic in by_topic, (t["bag"], topic)
        model = METHODS.get(t["method"], (t["method"],))[0]  # a round's method is its model
        if model not in ("none", "coulomb"):
            assert model in {m.name for m in by_topic["/friction_model"]}, t["bag"]
        assert list(by_topic["/mock/object_truth"][-1].displacement_mm) == pytest.approx(t["displacement_mm"], abs=0.5)
        assert len(by_topic.get("/slip_events", [])) >= t["hearing"]["events"]
