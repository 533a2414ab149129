"""The paper's evaluation protocol (config/demo.yaml) and its report, without ROS.

Configurations of objects on the tray, the six methods of Tables I and II (no constraint,
Coulomb, Learned-PLA, Learned-Glass, and the two ablations capped at the Learned-Glass
duration) and the Oracle (the simulator's own alpha_true, sim.truth_model, with the true mu_s:
the yardstick every method is reported against), the summary of executed transports (mean
displacement in mm, falls, durations, planning times), what the slip detector heard of them
against the simulator's truth (hearing_summary), and the Markdown report with PNG plots beside
the paper's figures.

Every wall-clock time in the results carries the machine it was taken on (`machine_context`):
the CPU count and the load average, since on a shared machine a planning time says little
without them.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.physics.friction import SIM_TRUTH_NAME

# method -> (friction model asked of the planner, whether its duration is the Learned-Glass one)
METHODS = {
    "none": ("none", False),
    "coulomb": ("coulomb", False),
    "learned_pla": ("learned_pla", False),
    "learned_glass": ("learned_glass", False),
    "as_none": ("none", True),
    "as_coulomb": ("coulomb", True),
    "oracle": (SIM_TRUTH_NAME, False),
}
ORACLE = "oracle"  # the simulator's own alpha_true and the true mu_s: the fastest transports that do not slide
METHOD_LABELS = {
    "none": "No constraint",
    "coulomb": "Coulomb",
    "learned_pla": "Learned-PLA",
    "learned_glass": "Learned-Glass",
    "as_none": "AS-No Constraints",
    "as_coulomb": "AS-Coulomb",
    "oracle": "Oracle",
}
CAPPED_AT = "learned_glass"  # the ablations run at this method's duration
TRANSPORT_SPEED = 1.6  # m/s: about the fastest tray speed of the demo's transports


def load_average() -> list[float]:
    """The system's load average over the last 1, 5 and 15 min (runnable processes), rounded to 0.01."""
    return [round(x, 2) for x in os.getloadavg()]


def machine_context(load_at_start: list[float] | None = None) -> dict:
    """What a wall-clock time taken now needs beside it: the CPU count and the load average.

    `load_at_start`: the load average (load_average()) when the timed span began; the load at
    its end is read now. A 1-min load above `cpus` means the timed work shared the cores.
    """
    context = {"cpus": os.cpu_count()}
    if load_at_start is not None:
        context["loadavg_1_5_15_at_start"] = list(load_at_start)
    context["loadavg_1_5_15_at_end"] = load_average()
    return context


def describe_machine(context: dict | None) -> str:
    """A machine_context() in words, e.g. '2 CPUs, load average 1/5/15 min 3.1/2.0/1.2 → 4.0/2.5/1.4'."""
    if not context:
        return "a machine whose CPU count and load were not recorded"
    loads = [context[k] for k in ("loadavg_1_5_15_at_start", "loadavg_1_5_15_at_end") if k in context]
    return f"{context['cpus']} CPUs, load average 1/5/15 min " + " → ".join(
        "/".join(f"{x:.1f}" for x in load) for load in loads
    )


@dataclasses.dataclass(frozen=True)
class Configuration:
    """Objects placed on the tray for one column of the paper's tables."""

    name: str
    label: str
    material: str
    mass: float  # kg, each
    height: float  # m, centroid above the tray surface
    count: int
    paper_displacement_mm: dict
    paper_duration_s: dict

    def objects(self, mu_s: float, around_radius: float) -> list[TransportedObject]:
        """The objects with this mu_s: one at the tray centre, or `count` evenly around it (tray frame, m)."""
        if self.count == 1:
            centroids = [(0.0, 0.0, self.height)]
        else:
            angles = [2.0 * math.pi * k / self.count for k in range(self.count)]
            centroids = [(around_radius * math.cos(a), around_radius * math.sin(a), self.height) for a in angles]
        return [
            TransportedObject(f"{self.name}_{k}", c, mu_s, self.mass, self.material) for k, c in enumerate(centroids)
        ]


@dataclasses.dataclass(frozen=True)
class DemoProtocol:
    start: tuple[float, float, float]  # m in `base`
    goal: tuple[float, float, float]
    executions: int
    around_radius: float  # m
    tilt_step: float  # rad
    training: dict  # model name -> material
    materials: dict  # material -> the simulator's true mu_s
    configurations: tuple[Configuration, ...]

    @classmethod
    def load(cls, path, quick: bool = False) -> DemoProtocol:
        import yaml

        with open(path, encoding="utf-8") as stream:
            raw = yaml.safe_load(stream)
        configurations = tuple(Configuration(**c) for c in raw["configurations"])
        executions = int(raw["executions"])
        if quick:
            keep = raw["quick"]["configurations"]
            configurations = tuple(c for c in configurations if c.name in keep)
            executions = int(raw["quick"]["executions"])
        unknown = {c.material for c in configurations} - set(raw["materials"])
        if unknown:
            raise ValueError(f"configurations name materials without a mu_s: {sorted(unknown)}")
        return cls(
            tuple(raw["start"]),
            tuple(raw["goal"]),
            executions,
            float(raw["around_radius"]),
            float(raw["tilt_step"]),
            dict(raw["training"]),
            dict(raw["materials"]),
            configurations,
        )


def driver_vibration(driver_config):
    """The mock driver's tray vibration (tray_physics.VibrationModel) as its parameters file sets it."""
    from tray_transport.ros.parameters import file_parameters
    from tray_transport.sim.tray_physics import VibrationModel

    parameters = file_parameters(driver_config)
    return VibrationModel(
        normal_gain=parameters["vibration_normal_gain"],
        tangential_gain=parameters["vibration_tangential_gain"],
        exponent=parameters["vibration_exponent"],
    )


def alpha_against_truth(weights_path, mu_s_true: float, driver_config) -> dict:
    """A trained model against the simulator's alpha_true(v): its MLP over the model's trained speeds (the
    paper's Fig. 5), and the alpha the planner gets (the safe curve, learning.safe_alpha) inside them and
    up to TRANSPORT_SPEED, where it must never lie above the truth.

    The vibration is the mock driver's (its parameters file, `driver_config`); alpha_true is
    taken at the simulator's mu_s of the material (tray_physics.VibrationModel.alpha_true).
    """
    from tray_transport.learning.alpha_model import load_alpha

    vibration = driver_vibration(driver_config)
    trained = load_alpha(weights_path)
    low, high = trained.info.speed_range
    speeds = np.linspace(low, high, 100)
    error = trained.network()(speeds)[0] - vibration.alpha_true(speeds, mu_s_true)
    # The published (safe) alpha against the truth over the speeds the transports use.
    transport = np.linspace(0.0, TRANSPORT_SPEED, 321)
    truth = np.maximum(vibration.alpha_true(transport, mu_s_true), 0.0)
    published = trained.exported()(transport)[0] - truth
    inside = (transport >= low) & (transport <= high)
    return {
        "published_rmse_to_transport_speed": float(np.sqrt(np.mean(published**2))),  # over [0, TRANSPORT_SPEED]
        "rmse_vs_alpha_true": float(np.sqrt(np.mean(error**2))),
        "speed_range_m_s": [float(low), float(high)],
        "published_rmse_in_range": float(np.sqrt(np.mean(published[inside] ** 2))),
        "published_max_above_alpha_true": float(published.max()),  # up to TRANSPORT_SPEED m/s; > 0: unsafe
    }


def summarise(transports: list[dict]) -> dict:
    """Per configuration and method: displacement (mm), falls, duration, planning time and its machine.

    `transports`: one dict per execution with configuration, method, duration_s, planning_time_s,
    planning_machine (machine_context() of the plan; absent in older results), displacement_mm
    (per object) and fell_off (per object). mean_displacement_mm is over all objects and
    executions, fallen ones included (as in Table I); mean_displacement_on_tray_mm over the
    objects that stayed on the tray, None when every one fell.
    """
    table: dict = {}
    for t in transports:
        cell = table.setdefault(t["configuration"], {}).setdefault(
            t["method"],
            {
                "displacements": [],
                "on_tray": [],
                "falls": 0,
                "objects": 0,
                "executions": 0,
                "duration_s": t["duration_s"],
                "planning_time_s": t["planning_time_s"],
                "planning_machine": t.get("planning_machine"),
            },
        )
        cell["displacements"] += list(t["displacement_mm"])
        cell["on_tray"] += [d for d, fell in zip(t["displacement_mm"], t["fell_off"]) if not fell]
        cell["falls"] += int(sum(t["fell_off"]))
        cell["objects"] += len(t["fell_off"])
        cell["executions"] += 1
    for methods in table.values():
        for cell in methods.values():
            cell["mean_displacement_mm"] = float(np.mean(cell.pop("displacements")))
            on_tray = cell.pop("on_tray")
            cell["mean_displacement_on_tray_mm"] = float(np.mean(on_tray)) if on_tray else None
    return table


def reductions(table: dict) -> dict:
    """Mean over configurations of the displacement change and duration change against Coulomb (%)."""
    out = {}
    for method in ("learned_pla", "learned_glass", "as_coulomb"):
        pairs = [(m[method], m["coulomb"]) for m in table.values() if method in m and "coulomb" in m]
        if not pairs:
            continue
        out[method] = {
            "displacement_change_pct": float(
                np.mean(
                    [100.0 * (a["mean_displacement_mm"] / max(c["mean_displacement_mm"], 1e-9) - 1.0) for a, c in pairs]
                )
            ),
            "duration_change_pct": float(
                np.mean([100.0 * (a["duration_s"] / c["duration_s"] - 1.0) for a, c in pairs])
            ),
        }
    return out


def against_oracle(table: dict) -> dict:
    """Per configuration and method: duration / the oracle's, mean displacement (mm) and falls.

    The oracle plans with the simulator's own friction law and the true mu_s, so its duration is
    the shortest that does not slide (up to the planner's optimality) and its displacement how
    close that comes to zero. Configurations without an oracle transport are left out.
    """
    out: dict = {}
    for configuration, methods in table.items():
        oracle = methods.get(ORACLE)
        if oracle is None:
            continue
        out[configuration] = {
            method: {
                "duration_ratio": cell["duration_s"] / oracle["duration_s"],
                "duration_s": cell["duration_s"],
                "displacement_mm": cell["mean_displacement_mm"],
                "falls": cell["falls"],
            }
            for method, cell in methods.items()
        }
    return out


SLID_MM = 0.5  # mm: a transport slid when an object moved at least this far on the tray (or fell off)
HEARD_AFTER_END_S = 0.5  # s after a trajectory's end in which a heard onset still belongs to that transport


def transport_slid(transport: dict) -> bool:
    """The simulator's ground truth: an object displaced >= SLID_MM (the displacement_mm of Table I,
    read once the objects are at rest) or fallen off the tray."""
    return any(d >= SLID_MM for d in transport["displacement_mm"]) or any(transport["fell_off"])


def _hearing_cell(transports: list[dict]) -> dict:
    """Counts of one set of transports: see hearing_summary."""
    slid = [transport_slid(t) for t in transports]
    heard = [bool(t["hearing"]["heard"]) for t in transports]
    errors = [
        abs(t["hearing"]["onset_s"] - t["hearing"]["true_onset_s"])
        for t in transports
        if t["hearing"]["heard"] and t["hearing"].get("true_onset_s") is not None
    ]
    backgrounds: dict = {}
    for t, was_heard in zip(transports, heard):
        if was_heard:
            name = t["hearing"].get("background") or "unnamed"
            backgrounds[name] = backgrounds.get(name, 0) + 1
    return {
        "transports": len(transports),
        "slid": sum(slid),
        "heard": sum(heard),
        "hits": sum(s and h for s, h in zip(slid, heard)),
        "false_alarms": sum(h and not s for s, h in zip(slid, heard)),
        "true_onsets": sum(t["hearing"].get("true_onset_s") is not None for t in transports),
        "onset_errors": len(errors),
        "median_abs_onset_error_s": float(np.median(errors)) if errors else None,
        "backgrounds": dict(sorted(backgrounds.items())),
    }


def hearing_summary(transports: list[dict]) -> dict:
    """What slip_detector_node heard of the transports, against the simulator's truth.

    Per configuration (its counts over every method) and, under "methods", per method:
    transports, slid (transport_slid), heard (a SlipEvent with its onset in the transport's
    window, from the trajectory's start to HEARD_AFTER_END_S s after its end), hits (heard among
    the slid), false_alarms (heard among the not slid), true_onsets (transports in whose window the
    mock reported a slip onset: also those that slid less than SLID_MM), median_abs_onset_error_s (s, the median
    over transports heard whose true onset the mock reported, of |heard onset - the first true
    onset|, or None) with onset_errors (how many), and backgrounds (first events per background
    model the detector named: "motion", "rehearsed"; "unnamed" where it named none).
    Transports without a "hearing" record (results of older demos) are left out.
    """
    grouped: dict = {}
    for t in transports:
        if "hearing" in t:
            grouped.setdefault(t["configuration"], {}).setdefault(t["method"], []).append(t)
    summary = {}
    for configuration, methods in grouped.items():
        summary[configuration] = _hearing_cell([t for cell in methods.values() for t in cell])
        summary[configuration]["methods"] = {method: _hearing_cell(cell) for method, cell in methods.items()}
    return summary


def _hearing_row(label: str, cell: dict) -> str:
    error = cell["median_abs_onset_error_s"]
    backgrounds = ", ".join(f"{name} {count}" for name, count in cell["backgrounds"].items()) or "–"
    return (
        f"| {label} | {cell['transports']} | {cell['slid']} | {cell['heard']} | {cell['hits']} of {cell['slid']} | "
        f"{cell['false_alarms']} of {cell['transports'] - cell['slid']} | {cell['true_onsets']} | "
        + (f"{1e3 * error:.0f} ms ({cell['onset_errors']})" if error is not None else "–")
        + f" | {backgrounds} |"
    )


def hearing_lines(configurations, summary: dict) -> list[str]:
    """The report's section on the slips heard during the transports (hearing_summary's table)."""
    if not summary:
        return []
    heard = sum(cell["heard"] for cell in summary.values())
    backgrounds: dict = {}
    for cell in summary.values():
        for name, count in cell["backgrounds"].items():
            backgrounds[name] = backgrounds.get(name, 0) + count
    lines = [
        "",
        "## Slips heard during the transports",
        "",
        f"A transport *slid* when the simulator's ground truth has an object displaced by at least {SLID_MM} mm "
        "(the displacement of Table I, once the objects are at rest) or fallen off; it was *heard* when "
        "slip_detector_node published a SlipEvent with its onset between the trajectory's start and "
        f"{HEARD_AFTER_END_S} s after its end. The onset error is |heard onset − the simulator's first onset| "
        "(in brackets: of how many transports); *simulator onsets* counts the transports in which the "
        f"simulator reported a slip onset at all, also those that slid less than {SLID_MM} mm. "
        + (
            "The events heard were scored against the background model "
            + ", ".join(f"'{name}' ({count} transports)" for name, count in sorted(backgrounds.items()))
            + "."
            if heard
            else "No transport was heard: a detector that listens only to rehearsed trajectories hears none of "
            "them, since the demo's transports are not rehearsed."
        ),
        "",
        "| configuration / method | transports | slid | heard | heard among slid | heard among not slid "
        "| simulator onsets | median onset error | background |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for configuration in configurations:
        cell = summary.get(configuration.name)
        if cell is None:
            continue
        lines.append(_hearing_row(f"**{configuration.label}**", cell))
        for method, label in METHOD_LABELS.items():
            if method in cell["methods"]:
                lines.append(_hearing_row(f"{configuration.label}: {label}", cell["methods"][method]))
    return lines


PAPER_REDUCTIONS = {"learned_pla": (-53.9, 12.6), "learned_glass": (-86.0, 27.0)}  # displacement, duration change %


def _cell(cell: dict | None) -> str:
    if cell is None:
        return "–"
    text = f"{cell['mean_displacement_mm']:.1f}"
    if cell["falls"]:
        text += f" ({cell['falls']}/{cell['objects']} fell)"
    return text


def _phases(results: dict) -> list[tuple[str, float, dict | None]]:
    """(name, wall time in s, machine_context or None) of every phase, in order; older results have no machine."""
    if "phases" in results:
        return [(name, phase["wall_time_s"], phase.get("machine")) for name, phase in results["phases"].items()]
    return [(name, seconds, None) for name, seconds in results.get("phase_wall_time_s", {}).items()]


def _load_1min(context: dict) -> str:
    """The 1-min load average of a machine_context(), at the start and end where both were read: 'load 3.1 → 4.0'."""
    loads = [context[k][0] for k in ("loadavg_1_5_15_at_start", "loadavg_1_5_15_at_end") if k in context]
    return "load " + " → ".join(f"{x:.1f}" for x in loads)


def _planning_cell(cell: dict | None) -> str:
    if cell is None:
        return "–"
    machine = cell.get("planning_machine")
    if not machine:
        return f"{cell['planning_time_s']:.3f}"
    return f"{cell['planning_time_s']:.3f} (load {machine['loadavg_1_5_15_at_end'][0]:.1f})"


def write_report(protocol: DemoProtocol, results: dict, out_dir) -> Path:
    """report.md with Tables I and II, the changes against Coulomb and planning times; PNG plots beside it."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = summarise(results["transports"])
    changes = reductions(table)
    configurations = [c for c in protocol.configurations if c.name in table]
    lines = [
        "# tray_transport demo: the paper's evaluation on the simulated workcell",
        "",
        f"Protocol: config/demo.yaml; {protocol.executions} executions per configuration and method; "
        f"tray level from {protocol.start} to {protocol.goal} m in `base`. "
        f"Wall time {results['wall_time_s']:.0f} s on {describe_machine(results.get('machine'))}; phases: "
        + ", ".join(
            f"{name} {seconds:.0f} s" + (f" ({_load_1min(machine)})" if machine else "")
            for name, seconds, machine in _phases(results)
        )
        + ".",
        "",
        f"## Static friction measured by tilting (mu_s = tan θ_min, steps of {protocol.tilt_step} rad)",
        "",
        "| material | measured mu_s | simulator's mu_s |",
        "|---|---|---|",
    ]
    for material, measured in results["mu_s"].items():
        lines.append(f"| {material} | {measured:.3f} | {protocol.materials[material]:.3f} |")
    lines += [
        "",
        "## Friction models learned from heard slips",
        "",
        "| model | material | slip events | trained speeds | validation RMSE "
        "| RMSE vs the simulator's α_true | α range | published α: RMSE in range, most above α_true "
        f"(0–{TRANSPORT_SPEED} m/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, model in results["models"].items():
        low, high = model["speed_range_m_s"]
        published = (
            f"{model['published_rmse_in_range']:.4f}, {model['published_max_above_alpha_true']:+.3f}"
            if "published_max_above_alpha_true" in model
            else "–"
        )
        lines.append(
            f"| {name} | {model['material']} | {model['samples']} | {low:.2f}–{high:.2f} m/s | "
            f"{model['validation_rmse']:.4f} | {model['rmse_vs_alpha_true']:.4f} | "
            f"{model['alpha_min']:.3f}–{model['alpha_max']:.3f} | {published} |"
        )
    header = "| method | " + " | ".join(c.label for c in configurations) + " |"
    rule = "|---|" + "---|" * len(configurations)
    lines += ["", "## Table I: mean object displacement [mm] after transport (ours / paper)", "", header, rule]
    for method, label in METHOD_LABELS.items():
        row = [
            f"{_cell(table[c.name].get(method))} / {c.paper_displacement_mm.get(method, '–')}" for c in configurations
        ]
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    lines += [
        "",
        "Paper: unconstrained time-optimal motions dropped every object (not tabled).",
        "",
        "## Table II: time [s] to transport (ours / paper)",
        "",
        header,
        rule,
    ]
    for method in ("none", "coulomb", "learned_pla", "learned_glass", ORACLE):
        row = [
            f"{table[c.name][method]['duration_s']:.3f} / {c.paper_duration_s.get(method, '–')}"
            if method in table[c.name]
            else "–"
            for c in configurations
        ]
        lines.append(f"| {METHOD_LABELS[method]} | " + " | ".join(row) + " |")
    lines += [
        "",
        "## Against Coulomb (mean over configurations)",
        "",
        "| method | displacement change | duration change | paper |",
        "|---|---|---|---|",
    ]
    for method, change in changes.items():
        paper = PAPER_REDUCTIONS.get(method)
        lines.append(
            f"| {METHOD_LABELS[method]} | {change['displacement_change_pct']:+.1f} % | "
            f"{change['duration_change_pct']:+.1f} % | "
            + (f"{paper[0]:+.1f} % / {paper[1]:+.1f} %" if paper else "–")
            + " |"
        )
    oracle = against_oracle(table)
    if oracle:
        lines += [
            "",
            "## Against the oracle (the simulator's own α_true and the true mu_s)",
            "",
            "Duration / the oracle's, and mean displacement [mm]; the oracle's row is its own duration [s].",
            "",
            header,
            rule,
        ]
        for method, label in METHOD_LABELS.items():
            row = []
            for c in configurations:
                cell = oracle.get(c.name, {}).get(method)
                if cell is None:
                    row.append("–")
                    continue
                first = f"{cell['duration_s']:.3f} s" if method == ORACLE else f"×{cell['duration_ratio']:.3f}"
                fell = f", {cell['falls']} fell" if cell["falls"] else ""
                row.append(f"{first}, {cell['displacement_mm']:.2f} mm{fell}")
            lines.append(f"| {label} | " + " | ".join(row) + " |")
    lines += hearing_lines(configurations, hearing_summary(results["transports"]))
    cpus = (results.get("machine") or {}).get("cpus")
    lines += [
        "",
        "## Planning time [s] (planner_node, wall clock)"
        + (" and the 1-min load average as the plan ended" if cpus else ""),
        "",
        (
            f"On {cpus} CPUs: a load above {cpus} means the planner shared its cores with other work, and its "
            "time is longer than on an idle machine (bench/bench_planner.py times the planner alone)."
            if cpus
            else "The machine's load was not recorded in this run."
        ),
        "",
        header,
        rule,
    ]
    for method, label in METHOD_LABELS.items():
        row = [_planning_cell(table[c.name].get(method)) for c in configurations]
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    lines += [
        "",
        "![displacement](displacement.png)",
        "",
        "Bars: the mean displacement of the objects left on the tray (Table I's means count the fallen "
        "ones too); a cross on the 'fell' row: every object fell off; hatched: some fell.",
        "",
        "![durations](durations.png)",
        "",
        "Hatched: objects fell off in those transports.",
        "",
    ]
    if results.get("online_rounds"):
        lines += online_round_lines(configurations, results["online_rounds"], results.get("oracle", {}))
        plot_online_rounds(results["online_rounds"], protocol, out_dir, results.get("models"))
    _plot(configurations, table, out_dir)
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _plot(configurations, table, out_dir: Path) -> None:
    """displacement.png and durations.png in out_dir (plot_figures), cropped to what is drawn."""
    import matplotlib.pyplot as plt

    for name, figure in plot_figures(configurations, table).items():
        figure.savefig(out_dir / f"{name}.png", dpi=110, bbox_inches="tight")
        plt.close(figure)


def method_bar(axis, position: float, height: float, width: float, colour, hatched: bool) -> None:
    """One method's bar of a configuration; hatched where some of its objects fell off."""
    axis.bar(
        position,
        height,
        width,
        color=colour,
        hatch="///" if hatched else None,
        edgecolor="white" if hatched else None,
        linewidth=0,
    )


def plot_figures(configurations, table) -> dict:
    """{'displacement', 'durations'}: matplotlib Figures of every method per configuration (summarise's
    table), the paper's values as black ticks.

    Displacement bars are the mean over the objects left on the tray; where some fell the bar is
    hatched and says how many, where all fell a cross in the method's colour stands on the
    'fell' row above the bars (a fallen object's displacement is only how far it got before it
    fell, so it is not drawn as one). The paper's 'Fail' stands on that row as a black tick.
    Duration bars are hatched where objects fell. Legends are below the axes, clear of the data.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    methods = list(METHOD_LABELS)
    colours = dict(zip(methods, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    x = np.arange(len(configurations))
    width = 0.84 / len(methods)
    offsets = {m: (i - len(methods) / 2 + 0.5) * width for i, m in enumerate(methods)}
    cells = {(c.name, m): table[c.name].get(m) for c in configurations for m in methods}

    def paper_values(key: str, method: str) -> list:
        return [getattr(c, key).get(method) for c in configurations]

    def numeric(values: list) -> list[float]:
        return [v if isinstance(v, (int, float)) else np.nan for v in values]

    def figure_with(title: str, ylabel: str):
        figure, axis = plt.subplots(figsize=(max(8.0, 1.7 * len(configurations)), 5.0), layout="constrained")
        axis.set_title(title, fontsize=10)
        axis.set_ylabel(ylabel)
        axis.set_xticks(x, [c.label for c in configurations])
        return figure, axis

    figures = {}

    def finish(figure, name: str, extra_handles: list) -> None:
        handles = [Patch(facecolor=colours[m], label=METHOD_LABELS[m]) for m in methods] + extra_handles
        figure.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)), fontsize=8, frameon=False)
        figures[name] = figure

    paper_tick = dict(marker="_", s=220, color="black", linewidths=1.6, zorder=4)

    # Displacement of the objects left on the tray.
    figure, axis = figure_with(
        "Mean displacement of the objects left on the tray\nsimulated workcell (bars) and the paper (black ticks)",
        "displacement [mm]",
    )
    on_tray = [
        cell["mean_displacement_on_tray_mm"]
        for cell in cells.values()
        if cell and cell["mean_displacement_on_tray_mm"] is not None
    ]
    paper_all = [v for m in methods for v in numeric(paper_values("paper_displacement_mm", m))]
    top = np.nanmax(on_tray + paper_all + [1.0])
    fell_row = 1.15 * top
    axis.axhline(1.07 * top, color="grey", linewidth=0.6, linestyle=":")
    for method in methods:
        positions = x + offsets[method]
        for position, configuration in zip(positions, configurations):
            cell = cells[(configuration.name, method)]
            if cell is None:
                continue
            if cell["mean_displacement_on_tray_mm"] is None:  # every object fell
                axis.scatter(
                    position,
                    fell_row,
                    marker="X",
                    s=60,
                    color=colours[method],
                    edgecolor="black",
                    linewidths=0.5,
                    zorder=5,
                )
                continue
            hatched = cell["falls"] > 0
            method_bar(axis, position, cell["mean_displacement_on_tray_mm"], width, colours[method], hatched)
            if hatched:
                axis.text(
                    position,
                    cell["mean_displacement_on_tray_mm"],
                    f"{cell['falls']}/{cell['objects']}\nfell",
                    ha="center",
                    va="bottom",
                    fontsize=6,
                )
        paper = paper_values("paper_displacement_mm", method)
        axis.scatter(positions, numeric(paper), **paper_tick)
        failed = [
            position for position, value in zip(positions, paper) if isinstance(value, str) and value.lower() == "fail"
        ]
        axis.scatter(failed, [fell_row] * len(failed), **paper_tick)
    ticks = [t for t in axis.get_yticks() if 0 <= t <= top]
    axis.set_yticks(ticks + [fell_row], [f"{t:g}" for t in ticks] + ["fell"])
    axis.set_ylim(0, 1.25 * top)
    finish(
        figure,
        "displacement",
        [
            Line2D(
                [], [], marker="X", linestyle="", color="grey", markeredgecolor="black", label="every object fell off"
            ),
            Patch(facecolor="dimgrey", hatch="///", edgecolor="white", label="some fell: mean of those left"),
            Line2D(
                [],
                [],
                marker="_",
                linestyle="",
                color="black",
                markersize=12,
                markeredgewidth=1.6,
                label="paper (on the fell row: its 'Fail')",
            ),
        ],
    )

    # Durations.
    figure, axis = figure_with(
        "Time to transport\nsimulated workcell (bars) and the paper (black ticks)", "duration [s]"
    )
    for method in methods:
        positions = x + offsets[method]
        for position, configuration in zip(positions, configurations):
            cell = cells[(configuration.name, method)]
            if cell is None:
                continue
            method_bar(axis, position, cell["duration_s"], width, colours[method], cell["falls"] > 0)
        axis.scatter(positions, numeric(paper_values("paper_duration_s", method)), **paper_tick)
    axis.set_ylim(0, 1.1 * axis.get_ylim()[1])
    finish(
        figure,
        "durations",
        [
            Patch(facecolor="dimgrey", hatch="///", edgecolor="white", label="objects fell off"),
            Line2D([], [], marker="_", linestyle="", color="black", markersize=12, markeredgewidth=1.6, label="paper"),
        ],
    )
    return figures


def online_round_lines(configurations, rounds: list[dict], oracle: dict) -> list[str]:
    """The report's section on the online rounds (demo.run_online_rounds): per round and configuration
    the mean displacement, falls and duration against the oracle; per round the slip events heard and
    the models in force after it, their alpha against the truth up to TRANSPORT_SPEED."""
    names = [c.name for c in configurations if c.name in rounds[0]["configurations"]]
    labels = {c.name: c.label for c in configurations}
    lines = [
        "",
        "## Online rounds: the loop live (hear, log, refresh, replan)",
        "",
        "Each configuration planned with the latest version of its material's learned model (else "
        f"{METHOD_LABELS[CAPPED_AT]}), heard, logged and refreshed by the trainer between rounds "
        "(learning.online_refresh). Cells: mean displacement mm / falls / duration ÷ the oracle's "
        "(" + ", ".join(f"{labels[n]} {oracle[n]['duration_s']:.3f} s" for n in names if n in oracle) + ").",
        "",
        "| round | " + " | ".join(labels[n] for n in names) + " | mean mm | slips heard | wall s |",
        "|---" * (len(names) + 4) + "|",
    ]
    for entry in rounds:
        cells = []
        for name in names:
            cell = entry["configurations"].get(name)
            ratio = f"{cell['duration_ratio']:.3f}" if cell and cell["duration_ratio"] else "-"
            cells.append(
                f"{cell['displacement_mm']:.2f} / {cell['falls']} / {ratio} ({cell['model']} v{cell['model_version']})"
                if cell
                else "-"
            )
        lines.append(
            f"| {entry['round']} | "
            + " | ".join(cells)
            + f" | {entry['mean_displacement_mm']:.3f} | {entry['slip_events_heard']} | {entry['wall_time_s']:.0f} |"
        )
    lines += [
        "",
        "Models after each round: version, events, and the alpha the planner gets against alpha_true "
        f"over 0–{TRANSPORT_SPEED} m/s (RMSE; the most it lies above the truth, > 0 is unsafe).",
        "",
        "| round | model | version | events | RMSE to alpha_true | max above alpha_true |",
        "|---|---|---|---|---|---|",
    ]
    for entry in rounds:
        for name, model in entry["models_after"].items():
            lines.append(
                f"| {entry['round']} | {name} | {model['version']} | {model['samples']} | "
                f"{model['published_rmse_to_transport_speed']:.3f} | {model['published_max_above_alpha_true']:+.3f} |"
            )
    lines += ["", "![online rounds](online_rounds.png)", ""]
    return lines


def plot_online_rounds(
    rounds: list[dict], protocol, out_dir: Path, offline_models: dict | None = None, driver_config=None
) -> None:
    """online_rounds.png: per configuration and round the mean displacement and the duration against the
    oracle's; per learned model, the published alpha(v) of the offline model (`offline_models`: results'
    "models", their weights_path) and of each version in force after a round, beside alpha_true."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tray_transport.resources import CONFIG_DIR

    vibration = driver_vibration(driver_config or CONFIG_DIR / "mock_ur5e_driver.yaml")
    models = list(protocol.training)
    figure, axes = plt.subplots(1, 2 + len(models), figsize=(4.6 * (2 + len(models)), 4.2), layout="constrained")
    numbers = [entry["round"] for entry in rounds]
    for name in rounds[0]["configurations"]:
        cells = [entry["configurations"].get(name, {}) for entry in rounds]
        axes[0].plot(numbers, [c.get("displacement_mm", np.nan) for c in cells], marker="o", label=name)
        axes[1].plot(numbers, [c.get("duration_ratio") or np.nan for c in cells], marker="o", label=name)
    axes[0].plot(numbers, [e["mean_displacement_mm"] for e in rounds], "k--", linewidth=2, label="mean")
    axes[0].set(title="Mean displacement per round", xlabel="round", ylabel="displacement [mm]", xticks=numbers)
    axes[1].axhline(1.0, color="black", linewidth=0.8)
    axes[1].set(title="Duration / the oracle's", xlabel="round", ylabel="ratio", xticks=numbers)
    axes[0].legend(fontsize=7)
    speeds = np.linspace(0.0, TRANSPORT_SPEED, 200)
    for axis, name in zip(axes[2:], models):
        material = protocol.training[name]
        axis.plot(
            speeds, np.maximum(vibration.alpha_true(speeds, protocol.materials[material]), 0.0), "k", label="alpha_true"
        )
        offline = (offline_models or {}).get(name)
        if offline:
            from tray_transport.learning.alpha_model import load_alpha

            alpha = load_alpha(offline["weights_path"]).exported()(speeds)[0]
            axis.plot(speeds, alpha, color="grey", linestyle=":", label="v1 (offline)")
        shown = set()
        for entry in rounds:
            model = entry["models_after"].get(name)
            if model and model["version"] not in shown:
                shown.add(model["version"])
                axis.plot(model["speeds"], model["alphas"], label=f"v{model['version']} (after round {entry['round']})")
        axis.set(
            title=f"{name}: published alpha ({material})", xlabel="tray speed [m/s]", ylabel="alpha", ylim=(0, 1.05)
        )
        axis.legend(fontsize=7)
    figure.savefig(Path(out_dir) / "online_rounds.png", dpi=110)
    plt.close(figure)
