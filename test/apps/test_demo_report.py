"""The demo's report without running the demo: machine context beside every timing, and the plots.

Built from made-up transports whose numbers are known (no ROS), so what the report and the
figures must show follows from them: the load recorded with each plan in its planning-time
cell, the CPU count and load with the wall times, every method (No constraint included) in both
plots, fallen objects drawn on a 'fell' row and not as displacement, the title and the legend
inside the figure and clear of the axes.
"""

import json
import os

import numpy as np
import pytest

from tray_transport.apps.demo_protocol import (
    METHOD_LABELS,
    DemoProtocol,
    machine_context,
    plot_figures,
    summarise,
    write_report,
)
from tray_transport.resources import CONFIG_DIR

REPO_RESULTS = os.path.join(os.path.dirname(__file__), "..", "..", "bench", "results", "demo", "results.json")
CPUS = 7  # a CPU count no test machine is likely to have, so the report must have taken it from the results
FELL_MM = 150.0  # the mock's displacement of an object that fell off


def outcome(configuration: str, method: str, count: int) -> tuple[list[float], list[bool]]:
    """(displacement of each object in mm, fell_off of each) in every execution of a configuration and method."""
    if method in ("none", "as_none"):  # every object falls
        return [FELL_MM] * count, [True] * count
    if configuration == "glass_small_x4" and method == "coulomb":  # one of four falls; the others moved 10 mm
        return [FELL_MM] + [10.0] * (count - 1), [True] + [False] * (count - 1)
    displacement = {"coulomb": 30.0, "learned_pla": 20.0, "learned_glass": 12.0, "as_coulomb": 25.0, "oracle": 0.5}[
        method
    ]
    return [displacement] * count, [False] * count


def planning_load(index: int) -> float:
    """The 1-min load recorded with plan number `index`: distinct per plan, so each cell shows its own."""
    return round(1.0 + 0.3 * index, 2)


@pytest.fixture(scope="module")
def protocol():
    return DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=True)


@pytest.fixture(scope="module")
def results(protocol):
    transports, index = [], 0
    for configuration in protocol.configurations:
        for method in METHOD_LABELS:
            load = planning_load(index)
            machine = {
                "cpus": CPUS,
                "loadavg_1_5_15_at_start": [load - 0.1, 1.0, 0.5],
                "loadavg_1_5_15_at_end": [load, 1.1, 0.6],
            }
            for execution in range(protocol.executions):
                displacement, fell = outcome(configuration.name, method, configuration.count)
                transports.append(
                    {
                        "configuration": configuration.name,
                        "method": method,
                        "execution": execution,
                        "duration_s": 0.7 if method == "none" else 1.0 + 0.01 * index,
                        "planning_time_s": 0.1 + 0.01 * index,
                        "planning_machine": machine,
                        "min_friction_margin": 0.0,
                        "displacement_mm": displacement,
                        "fell_off": fell,
                    }
                )
            index += 1
    phases = {
        name: {
            "wall_time_s": seconds,
            "machine": {
                "cpus": CPUS,
                "loadavg_1_5_15_at_start": [start, 1.0, 0.5],
                "loadavg_1_5_15_at_end": [start + 1.0, 1.2, 0.6],
            },
        }
        for name, seconds, start in (
            ("start-up and tilt test", 20.0, 0.5),
            ("collection", 60.0, 1.5),
            ("training", 5.0, 2.5),
            ("transports", 40.0, 3.5),
        )
    }
    return {
        "quick": True,
        "mu_s": {m: protocol.materials[m] for m in ("PLA", "glass")},
        "models": {},
        "phases": phases,
        "planning_failures": [],
        "transports": transports,
        "wall_time_s": 125.0,
        "machine": {
            "cpus": CPUS,
            "loadavg_1_5_15_at_start": [0.5, 0.25, 0.12],
            "loadavg_1_5_15_at_end": [4.5, 2.75, 1.12],
        },
    }


def test_machine_context_is_the_cpu_count_and_the_load_average_now():
    before = os.getloadavg()
    context = machine_context([1.5, 2.5, 3.5])
    after = os.getloadavg()
    assert context["cpus"] == os.cpu_count()
    assert context["loadavg_1_5_15_at_start"] == [1.5, 2.5, 3.5]
    for value, a, b in zip(context["loadavg_1_5_15_at_end"], before, after):
        assert min(a, b) - 0.005 <= value <= max(a, b) + 0.005
    assert "loadavg_1_5_15_at_start" not in machine_context()


def test_report_puts_the_load_beside_every_timing(protocol, results, tmp_path):
    report = write_report(protocol, results, tmp_path).read_text()
    assert f"Wall time 125 s on {CPUS} CPUs, load average 1/5/15 min 0.5/0.2/0.1 → 4.5/2.8/1.1" in report
    for name, phase in results["phases"].items():
        start, end = phase["machine"]["loadavg_1_5_15_at_start"][0], phase["machine"]["loadavg_1_5_15_at_end"][0]
        assert f"{name} {phase['wall_time_s']:.0f} s (load {start:.1f} → {end:.1f})" in report
    planning = report.split("## Planning time")[1].split("![")[0]
    assert f"On {CPUS} CPUs" in planning
    rows = {
        line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
        for line in planning.splitlines()
        if line.startswith("| ") and not line.startswith("| method")
    }
    index = 0
    for c, configuration in enumerate(protocol.configurations):
        for method, label in METHOD_LABELS.items():
            expected = f"{0.1 + 0.01 * index:.3f} (load {planning_load(index):.1f})"
            assert rows[label][c] == expected, (configuration, method)
            index += 1


def test_report_of_a_run_without_machine_context_says_so(protocol, tmp_path):
    """The recorded full run predates the machine context: its report is still made, and says the load is unknown."""
    recorded = json.loads(open(REPO_RESULTS, encoding="utf-8").read())
    full = DemoProtocol.load(CONFIG_DIR / "demo.yaml", quick=recorded["quick"])
    report = write_report(full, recorded, tmp_path).read_text()
    assert "CPU count and load were not recorded" in report and "load was not recorded" in report
    assert "(load" not in report
    for name in ("displacement.png", "durations.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name


def test_summary_separates_the_objects_left_on_the_tray(results):
    table = summarise(results["transports"])
    partial = table["glass_small_x4"]["coulomb"]
    assert partial["falls"] == 2 and partial["objects"] == 8  # one of four in each of the two executions
    assert partial["mean_displacement_on_tray_mm"] == pytest.approx(10.0)
    assert partial["mean_displacement_mm"] == pytest.approx((FELL_MM + 3 * 10.0) / 4)
    assert table["cube_x1"]["none"]["mean_displacement_on_tray_mm"] is None


def _colours(figure) -> dict:
    """Method label -> RGBA of its patch in the figure's legend."""
    (legend,) = figure.legends
    return {
        text.get_text(): tuple(patch.get_facecolor())
        for text, patch in zip(legend.get_texts(), legend.get_patches())
        if text.get_text() in METHOD_LABELS.values()
    }


def _bars(axis, colour) -> list:
    return sorted((p for p in axis.patches if np.allclose(p.get_facecolor(), colour)), key=lambda p: p.get_x())


def _points(axis, colour) -> np.ndarray:
    points = [
        collection.get_offsets()[i]
        for collection in axis.collections
        for i in range(len(collection.get_offsets()))
        if len(collection.get_facecolors()) and np.allclose(collection.get_facecolors()[0], colour)
    ]
    return np.array(points).reshape(-1, 2)


@pytest.fixture(scope="module")
def figures(protocol, results):
    import matplotlib.pyplot as plt

    table = summarise(results["transports"])
    made = plot_figures(list(protocol.configurations), table)
    yield made, table
    for figure in made.values():
        plt.close(figure)


def test_both_plots_show_every_method(figures):
    made, _ = figures
    for name, figure in made.items():
        assert set(_colours(figure)) == set(METHOD_LABELS.values()), name
        assert len(set(_colours(figure).values())) == len(METHOD_LABELS), name  # one colour each


def test_fallen_objects_are_on_the_fell_row_not_drawn_as_displacement(protocol, figures):
    made, table = figures
    figure = made["displacement"]
    axis = figure.axes[0]
    colours = _colours(figure)
    labels = {t.get_text(): y for t, y in zip(axis.get_yticklabels(), axis.get_yticks())}
    fell_row = labels["fell"]
    highest_bar = max(p.get_height() for p in axis.patches)
    assert fell_row > highest_bar
    for method in ("none", "as_none"):  # every object fell in every configuration
        assert _bars(axis, colours[METHOD_LABELS[method]]) == [], method
        points = _points(axis, colours[METHOD_LABELS[method]])
        assert len(points) == len(protocol.configurations) and np.allclose(points[:, 1], fell_row), method
    # One of four fell under Coulomb in glass_small_x4: its bar is the 10 mm of those left, hatched and labelled.
    coulomb = _bars(axis, colours["Coulomb"])
    assert [b.get_height() for b in coulomb] == pytest.approx([30.0, 10.0])
    assert not coulomb[0].get_hatch() and coulomb[1].get_hatch()
    assert any(t.get_text() == "2/8\nfell" for t in axis.texts)
    # Durations: No constraint's bars are its durations, hatched since its objects fell.
    durations = made["durations"].axes[0]
    none_bars = _bars(durations, _colours(made["durations"])["No constraint"])
    assert [b.get_height() for b in none_bars] == pytest.approx(
        [table[c.name]["none"]["duration_s"] for c in protocol.configurations]
    )
    assert all(b.get_hatch() for b in none_bars)
    assert not any(b.get_hatch() for b in _bars(durations, _colours(made["durations"])["Learned-Glass"]))


def test_title_and_legend_fit_the_figure_clear_of_the_axes(figures):
    made, _ = figures
    for name, figure in made.items():
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        frame = figure.bbox
        axis = figure.axes[0]
        title = axis.title.get_window_extent(renderer)
        assert frame.x0 <= title.x0 and title.x1 <= frame.x1 and title.y1 <= frame.y1, (name, title, frame)
        (legend,) = figure.legends
        box = legend.get_window_extent(renderer)
        assert box.y1 <= axis.get_window_extent(renderer).y0, name  # below the axes: hides no bar or tick
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0, (name, box, frame)
        for tick in axis.get_xticklabels():  # and below the configuration names
            assert box.y1 <= tick.get_window_extent(renderer).y0 + 1e-6, name
