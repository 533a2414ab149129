"""The demo's Oracle method (the simulator's own alpha_true): every method reported against it.

Made-up transports of known durations and displacements (no ROS): the ratios and means the
report and results.json must carry follow from them by hand.
"""

import pytest

from tray_transport.apps.demo_protocol import (
    METHODS,
    ORACLE,
    DemoProtocol,
    against_oracle,
    summarise,
    write_report,
)
from tray_transport.physics.friction import SIM_TRUTH_NAME
from tray_transport.resources import CONFIG_DIR

DURATIONS = {"coulomb": 1.0, "learned_glass": 1.3, ORACLE: 1.25}
DISPLACEMENTS = {"coulomb": [20.0, 30.0], "learned_glass": [4.0, 6.0], ORACLE: [0.2, 0.4]}


def transports(configuration: str, falls_for: str | None = None) -> list[dict]:
    out = []
    for method, duration in DURATIONS.items():
        for execution, displacement in enumerate(DISPLACEMENTS[method]):
            out.append(
                {
                    "configuration": configuration,
                    "method": method,
                    "execution": execution,
                    "duration_s": duration,
                    "planning_time_s": 0.1,
                    "displacement_mm": [displacement],
                    "fell_off": [method == falls_for and execution == 0],
                }
            )
    return out


def test_the_oracle_plans_with_the_simulators_own_law():
    assert METHODS[ORACLE] == (SIM_TRUTH_NAME, False)


def test_every_method_is_reported_as_its_duration_over_the_oracles_and_its_displacement():
    table = summarise(transports("cube_x1", falls_for="coulomb"))
    against = against_oracle(table)["cube_x1"]
    assert against["coulomb"]["duration_ratio"] == pytest.approx(1.0 / 1.25)
    assert against["learned_glass"]["duration_ratio"] == pytest.approx(1.3 / 1.25)
    assert against[ORACLE]["duration_ratio"] == pytest.approx(1.0)
    assert against["coulomb"]["displacement_mm"] == pytest.approx(25.0)
    assert against[ORACLE]["displacement_mm"] == pytest.approx(0.3)
    assert against["coulomb"]["falls"] == 1 and against[ORACLE]["falls"] == 0


def test_a_configuration_without_an_oracle_transport_is_left_out():
    runs = [t for t in transports("cube_x1") if t["method"] != ORACLE] + transports("glass_small_x4")
    assert set(against_oracle(summarise(runs))) == {"glass_small_x4"}


def test_the_report_has_the_oracle_rows(tmp_path):
    protocol = DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=True)
    runs = transports("cube_x1") + transports("glass_small_x4")
    results = {"mu_s": {}, "models": {}, "transports": runs, "wall_time_s": 1.0}
    text = write_report(protocol, results, tmp_path).read_text(encoding="utf-8")
    section = text.split("## Against the oracle")[1].split("\n## ")[0]
    assert "| Oracle | 1.250 s, 0.30 mm | 1.250 s, 0.30 mm |" in section
    assert "| Learned-Glass | ×1.040, 5.00 mm | ×1.040, 5.00 mm |" in section
    assert "| Coulomb | ×0.800, 25.00 mm | ×0.800, 25.00 mm |" in section
