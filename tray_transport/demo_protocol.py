"""The paper's evaluation protocol (config/demo.yaml) and its report, without ROS.

Configurations of objects on the tray, the six methods of Tables I and II (no constraint,
Coulomb, Learned-PLA, Learned-Glass, and the two ablations capped at the Learned-Glass
duration), the summary of executed transports (mean displacement in mm, falls, durations,
planning times), and the Markdown report with PNG plots beside the paper's figures.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from tray_transport.friction import TransportedObject

# method -> (friction model asked of the planner, whether its duration is the Learned-Glass one)
METHODS = {
    "none": ("none", False),
    "coulomb": ("coulomb", False),
    "learned_pla": ("learned_pla", False),
    "learned_glass": ("learned_glass", False),
    "as_none": ("none", True),
    "as_coulomb": ("coulomb", True),
}
METHOD_LABELS = {
    "none": "No constraint", "coulomb": "Coulomb", "learned_pla": "Learned-PLA", "learned_glass": "Learned-Glass",
    "as_none": "AS-No Constraints", "as_coulomb": "AS-Coulomb",
}
CAPPED_AT = "learned_glass"  # the ablations run at this method's duration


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
        return [TransportedObject(f"{self.name}_{k}", c, mu_s, self.mass, self.material) for k, c in enumerate(centroids)]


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
    def load(cls, path, quick: bool = False) -> "DemoProtocol":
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
        return cls(tuple(raw["start"]), tuple(raw["goal"]), executions, float(raw["around_radius"]),
                   float(raw["tilt_step"]), dict(raw["training"]), dict(raw["materials"]), configurations)


def alpha_against_truth(weights_path, mu_s_true: float, driver_config) -> dict:
    """A trained model against the simulator's alpha_true(v) over the model's trained speeds.

    The vibration is the mock driver's (its parameters file, `driver_config`); alpha_true is
    taken at the simulator's mu_s of the material (tray_physics.VibrationModel.alpha_true).
    """
    import yaml

    from tray_transport.learning import load_alpha
    from tray_transport.sim.tray_physics import VibrationModel

    with open(driver_config, encoding="utf-8") as stream:
        parameters = yaml.safe_load(stream)["mock_ur5e_driver"]["ros__parameters"]
    vibration = VibrationModel(normal_gain=parameters["vibration_normal_gain"],
                               tangential_gain=parameters["vibration_tangential_gain"],
                               exponent=parameters["vibration_exponent"])
    trained = load_alpha(weights_path)
    low, high = trained.info.speed_range
    speeds = np.linspace(low, high, 100)
    error = trained.exported()(speeds)[0] - vibration.alpha_true(speeds, mu_s_true)
    return {"rmse_vs_alpha_true": float(np.sqrt(np.mean(error**2))), "speed_range_m_s": [float(low), float(high)]}


def summarise(transports: list[dict]) -> dict:
    """Per configuration and method: mean displacement (mm, all objects and executions), falls, duration, planning.

    `transports`: one dict per execution with configuration, method, duration_s, planning_time_s,
    displacement_mm (per object) and fell_off (per object).
    """
    table: dict = {}
    for t in transports:
        cell = table.setdefault(t["configuration"], {}).setdefault(t["method"], {
            "displacements": [], "falls": 0, "objects": 0, "executions": 0, "duration_s": t["duration_s"],
            "planning_time_s": t["planning_time_s"]})
        cell["displacements"] += list(t["displacement_mm"])
        cell["falls"] += int(sum(t["fell_off"]))
        cell["objects"] += len(t["fell_off"])
        cell["executions"] += 1
    for methods in table.values():
        for cell in methods.values():
            cell["mean_displacement_mm"] = float(np.mean(cell.pop("displacements")))
    return table


def reductions(table: dict) -> dict:
    """Mean over configurations of the displacement change and duration change against Coulomb (%)."""
    out = {}
    for method in ("learned_pla", "learned_glass", "as_coulomb"):
        pairs = [(m[method], m["coulomb"]) for m in table.values() if method in m and "coulomb" in m]
        if not pairs:
            continue
        out[method] = {
            "displacement_change_pct": float(np.mean([100.0 * (a["mean_displacement_mm"] / max(c["mean_displacement_mm"], 1e-9) - 1.0)
                                                     for a, c in pairs])),
            "duration_change_pct": float(np.mean([100.0 * (a["duration_s"] / c["duration_s"] - 1.0) for a, c in pairs])),
        }
    return out


PAPER_REDUCTIONS = {"learned_pla": (-53.9, 12.6), "learned_glass": (-86.0, 27.0)}  # displacement, duration change %


def _cell(cell: dict | None) -> str:
    if cell is None:
        return "–"
    text = f"{cell['mean_displacement_mm']:.1f}"
    if cell["falls"]:
        text += f" ({cell['falls']}/{cell['objects']} fell)"
    return text


def write_report(protocol: DemoProtocol, results: dict, out_dir) -> Path:
    """report.md with Tables I and II, the changes against Coulomb and planning times; PNG plots beside it."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = summarise(results["transports"])
    changes = reductions(table)
    configurations = [c for c in protocol.configurations if c.name in table]
    lines = [
        "# tray_transport demo: the paper's evaluation on the simulated workcell", "",
        f"Protocol: config/demo.yaml; {protocol.executions} executions per configuration and method; "
        f"tray level from {protocol.start} to {protocol.goal} m in `base`. "
        f"Wall time {results['wall_time_s']:.0f} s ("
        + ", ".join(f"{name} {seconds:.0f} s" for name, seconds in results.get("phase_wall_time_s", {}).items())
        + ").", "",
        "## Static friction measured by tilting (mu_s = tan θ_min, steps of "
        f"{protocol.tilt_step} rad)", "",
        "| material | measured mu_s | simulator's mu_s |", "|---|---|---|",
    ]
    for material, measured in results["mu_s"].items():
        lines.append(f"| {material} | {measured:.3f} | {protocol.materials[material]:.3f} |")
    lines += ["", "## Friction models learned from heard slips", "",
              "| model | material | slip events | trained speeds | validation RMSE | RMSE vs the simulator's α_true | α range |",
              "|---|---|---|---|---|---|---|"]
    for name, model in results["models"].items():
        low, high = model["speed_range_m_s"]
        lines.append(f"| {name} | {model['material']} | {model['samples']} | {low:.2f}–{high:.2f} m/s | "
                     f"{model['validation_rmse']:.4f} | {model['rmse_vs_alpha_true']:.4f} | "
                     f"{model['alpha_min']:.3f}–{model['alpha_max']:.3f} |")
    header = "| method | " + " | ".join(c.label for c in configurations) + " |"
    rule = "|---|" + "---|" * len(configurations)
    lines += ["", "## Table I: mean object displacement [mm] after transport (ours / paper)", "", header, rule]
    for method, label in METHOD_LABELS.items():
        row = [f"{_cell(table[c.name].get(method))} / {c.paper_displacement_mm.get(method, '–')}" for c in configurations]
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    lines += ["", "Paper: unconstrained time-optimal motions dropped every object (not tabled).", "",
              "## Table II: time [s] to transport (ours / paper)", "", header, rule]
    for method in ("none", "coulomb", "learned_pla", "learned_glass"):
        row = [f"{table[c.name][method]['duration_s']:.3f} / {c.paper_duration_s.get(method, '–')}"
               if method in table[c.name] else "–" for c in configurations]
        lines.append(f"| {METHOD_LABELS[method]} | " + " | ".join(row) + " |")
    lines += ["", "## Against Coulomb (mean over configurations)", "",
              "| method | displacement change | duration change | paper |", "|---|---|---|---|"]
    for method, change in changes.items():
        paper = PAPER_REDUCTIONS.get(method)
        lines.append(f"| {METHOD_LABELS[method]} | {change['displacement_change_pct']:+.1f} % | "
                     f"{change['duration_change_pct']:+.1f} % | "
                     + (f"{paper[0]:+.1f} % / {paper[1]:+.1f} %" if paper else "–") + " |")
    lines += ["", "## Planning time [s] (planner_node, wall clock)", "", header, rule]
    for method, label in METHOD_LABELS.items():
        row = [f"{table[c.name][method]['planning_time_s']:.3f}" if method in table[c.name] else "–" for c in configurations]
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    lines += ["", "![displacement](displacement.png)", "", "![durations](durations.png)", ""]
    _plot(configurations, table, out_dir)
    path = out_dir / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _plot(configurations, table, out_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m in METHOD_LABELS if m != "none"]
    x = np.arange(len(configurations))
    width = 0.8 / len(methods)
    for name, key, ylabel, paper_key in (
        ("displacement", "mean_displacement_mm", "mean displacement [mm]", "paper_displacement_mm"),
        ("durations", "duration_s", "duration [s]", "paper_duration_s"),
    ):
        figure, axis = plt.subplots(figsize=(max(6.0, 1.4 * len(configurations)), 4.0))
        for i, method in enumerate(methods):
            ours = [table[c.name].get(method, {}).get(key, np.nan) for c in configurations]
            axis.bar(x + (i - len(methods) / 2 + 0.5) * width, ours, width, label=METHOD_LABELS[method])
            paper = [getattr(c, paper_key).get(method) for c in configurations]
            paper = [p if isinstance(p, (int, float)) else np.nan for p in paper]
            axis.scatter(x + (i - len(methods) / 2 + 0.5) * width, paper, marker="_", s=200, color="black",
                         zorder=3, label="paper" if i == 0 else None)
        axis.set_xticks(x, [c.label for c in configurations])
        axis.set_ylabel(ylabel)
        axis.set_title(f"{ylabel}: simulated workcell (bars) and the paper (black ticks)")
        axis.legend(fontsize=7, ncol=3)
        figure.tight_layout()
        figure.savefig(out_dir / f"{name}.png", dpi=110)
        plt.close(figure)
