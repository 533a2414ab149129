"""What the demo's report says the slip detector heard of the transports, from made-up transports.

Each transport below is built with a known truth (displacement, falls), a known hearing and
known onsets, so the counts per configuration and method (slid, heard, hits, false alarms),
the median |onset error| and the report's table follow by hand.
"""

import json
import os

import pytest

from tray_transport.apps.demo_protocol import (
    SLID_MM,
    DemoProtocol,
    hearing_summary,
    transport_slid,
    write_report,
)
from tray_transport.resources import CONFIG_DIR

REPO_RESULTS = os.path.join(os.path.dirname(__file__), "..", "..", "bench", "results", "demo", "results.json")


def transport(configuration, method, displacement, fell=None, heard=None, true_onset=None, background="motion"):
    """One execution: `heard` is the heard onset (s after start) or None; `true_onset` the mock's first onset."""
    fell = fell or [False] * len(displacement)
    return {
        "configuration": configuration,
        "method": method,
        "execution": 0,
        "duration_s": 1.2,
        "planning_time_s": 0.5,
        "min_friction_margin": 0.0,
        "displacement_mm": displacement,
        "fell_off": fell,
        "hearing": {
            "heard": heard is not None,
            "events": int(heard is not None),
            "onset_s": heard,
            "object_name": f"{configuration}_0" if heard is not None else None,
            "alpha": 0.8 if heard is not None else None,
            "confidence": 0.9 if heard is not None else None,
            "background": background if heard is not None else None,
            "true_onset_s": true_onset,
            "true_object_name": f"{configuration}_0" if true_onset is not None else None,
        },
    }


TRANSPORTS = [
    # Cube, Coulomb: slid and heard 20 ms late; slid (0.6 mm) unheard; 0.3 mm heard (a false alarm, by a
    # detector that named no background); 0.49 mm unheard; fell off after 0.2 mm, heard 60 ms late.
    transport("cube_x1", "coulomb", [2.0], heard=0.40, true_onset=0.38),
    transport("cube_x1", "coulomb", [0.6], true_onset=0.41),
    transport("cube_x1", "coulomb", [0.3], heard=0.70, background=""),
    transport("cube_x1", "coulomb", [0.49]),
    transport("cube_x1", "coulomb", [0.2], fell=[True], heard=0.56, true_onset=0.50),
    # Cube, oracle: nothing slid (the simulator reports a 0.1 mm slip's onset), nothing heard.
    transport("cube_x1", "oracle", [0.1], true_onset=0.39),
    transport("cube_x1", "oracle", [0.0]),
    # Four glasses, Learned-Glass: one at exactly SLID_MM, heard 100 ms early against the rehearsal.
    transport(
        "glass_small_x4", "learned_glass", [0.1, SLID_MM, 0.2, 0.0], heard=0.20, true_onset=0.30, background="rehearsed"
    ),
]
OLD = {key: value for key, value in TRANSPORTS[0].items() if key != "hearing"}  # a transport of an older demo


def test_slid_is_half_a_millimetre_or_a_fall():
    assert SLID_MM == 0.5
    assert [transport_slid(t) for t in TRANSPORTS] == [True, True, False, False, True, False, False, True]


def test_summary_counts_per_configuration_and_method():
    summary = hearing_summary(TRANSPORTS + [OLD])
    assert set(summary) == {"cube_x1", "glass_small_x4"}
    coulomb = summary["cube_x1"]["methods"]["coulomb"]
    assert {
        k: coulomb[k] for k in ("transports", "slid", "heard", "hits", "false_alarms", "true_onsets", "onset_errors")
    } == {
        "transports": 5,  # the older transport, without a hearing, is left out
        "slid": 3,
        "heard": 3,
        "hits": 2,
        "false_alarms": 1,
        "true_onsets": 3,  # the 0.6 mm slide's onset too, unheard
        "onset_errors": 2,  # the false alarm has no true onset
    }
    assert coulomb["median_abs_onset_error_s"] == pytest.approx(0.04)  # median of 0.02 and 0.06
    assert coulomb["backgrounds"] == {"motion": 2, "unnamed": 1}
    oracle = summary["cube_x1"]["methods"]["oracle"]
    assert (oracle["transports"], oracle["slid"], oracle["heard"], oracle["median_abs_onset_error_s"]) == (
        2,
        0,
        0,
        None,
    )
    cube = summary["cube_x1"]
    assert (cube["transports"], cube["slid"], cube["heard"], cube["hits"], cube["false_alarms"]) == (7, 3, 3, 2, 1)
    assert cube["true_onsets"] == 4
    assert cube["median_abs_onset_error_s"] == pytest.approx(0.04)
    glass = summary["glass_small_x4"]
    assert (glass["transports"], glass["slid"], glass["hits"], glass["false_alarms"]) == (1, 1, 1, 0)
    assert glass["median_abs_onset_error_s"] == pytest.approx(0.10)
    assert glass["backgrounds"] == {"rehearsed": 1}
    json.dumps(summary)  # goes into results.json as it is


def results_of(transports):
    return {"mu_s": {}, "models": {}, "transports": transports, "wall_time_s": 10.0}


@pytest.fixture(scope="module")
def protocol():
    return DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=True)


def hearing_section(report: str) -> str:
    return report.split("## Slips heard during the transports")[1].split("\n## ")[0]


def test_report_tables_the_counts_and_says_what_slid_means(protocol, tmp_path):
    section = hearing_section(write_report(protocol, results_of(TRANSPORTS), tmp_path).read_text())
    assert "at least 0.5 mm" in section and "fallen off" in section
    assert "'motion' (2 transports), 'rehearsed' (1 transports), 'unnamed' (1 transports)" in section
    rows = [line for line in section.splitlines() if line.startswith("| ") and not line.startswith("| configuration")]
    assert rows == [
        "| **Cube ×1** | 7 | 3 | 3 | 2 of 3 | 1 of 4 | 4 | 40 ms (2) | motion 2, unnamed 1 |",
        "| Cube ×1: Coulomb | 5 | 3 | 3 | 2 of 3 | 1 of 2 | 3 | 40 ms (2) | motion 2, unnamed 1 |",
        "| Cube ×1: Oracle | 2 | 0 | 0 | 0 of 0 | 0 of 2 | 1 | – | – |",
        "| **Glass small ×4** | 1 | 1 | 1 | 1 of 1 | 0 of 0 | 1 | 100 ms (1) | rehearsed 1 |",
        "| Glass small ×4: Learned-Glass | 1 | 1 | 1 | 1 of 1 | 0 of 0 | 1 | 100 ms (1) | rehearsed 1 |",
    ]


def test_report_says_so_when_nothing_was_heard(protocol, tmp_path):
    unheard = [transport("cube_x1", "coulomb", [2.0], true_onset=0.38), transport("cube_x1", "oracle", [0.1])]
    section = hearing_section(write_report(protocol, results_of(unheard), tmp_path).read_text())
    assert "No transport was heard" in section
    assert "| Cube ×1: Coulomb | 1 | 1 | 0 | 0 of 1 | 0 of 0 | 1 | – | – |" in section


def test_results_of_an_older_demo_have_no_hearing_section(protocol, tmp_path):
    recorded = json.loads(open(REPO_RESULTS, encoding="utf-8").read())
    assert not any("hearing" in t for t in recorded["transports"])
    assert hearing_summary(recorded["transports"]) == {}
    assert "## Slips heard" not in write_report(protocol, recorded, tmp_path).read_text()
