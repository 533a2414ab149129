"""The collection grid's planner arcs: order, names, checks, and what they are planned for."""

import dataclasses

import pytest
import yaml

from tray_transport.data.collection import ARC, LINE, ArcSettings, CollectionGrid
from tray_transport.resources import CONFIG_DIR, DEFAULT_COLLECTION_GRID


@pytest.fixture(scope="module")
def grid():
    return CollectionGrid.load(DEFAULT_COLLECTION_GRID)


def test_arcs_follow_the_lines_each_level_calibrated_before_its_objects(grid):
    runs = grid.executions()
    kinds = [r.kind for r in runs]
    assert kinds == sorted(kinds, key=lambda k: k != LINE)  # every line first, then the arcs
    arcs = [r for r in runs if r.kind == ARC]
    per_level = 2 * (grid.arcs.calibrations_per_direction + grid.arcs.executions_per_direction * len(grid.arcs.objects))
    assert len(arcs) == len(grid.arcs.levels) * per_level
    assert len({r.id for r in runs}) == len(runs)  # ids name bags and manifest lines
    for level in grid.arcs.levels:
        mine = [r for r in arcs if r.level == level]
        purposes = [r.purpose for r in mine]
        assert purposes[: 2 * grid.arcs.calibrations_per_direction] == ["calibration"] * (
            2 * grid.arcs.calibrations_per_direction
        )
        assert [r.direction for r in mine] == ["out", "back"] * (len(mine) // 2)  # each starts where the last ended
        assert {r.object.name for r in mine if r.object} == {o.name for o in grid.arcs.objects}
        assert len({r.setting for r in mine}) == 1  # one trajectory per direction: the detector knows it


def test_an_arc_is_planned_between_the_arc_endpoints_for_the_reference_at_its_level(grid):
    assert grid.endpoints("out", ARC) == (grid.arcs.start, grid.arcs.goal)
    assert grid.endpoints("back", ARC) == (grid.arcs.goal, grid.arcs.start)
    assert grid.endpoints("out") == (grid.line_start, grid.line_goal)
    glass = next(o for o in grid.arcs.objects if o.name == grid.arcs.reference_object)
    reference = grid.arcs.reference(0.55)
    assert reference.mu_s == pytest.approx(0.55 * glass.mu_s) and reference.centroid == glass.centroid
    arc = next(r for r in grid.executions() if r.kind == ARC)
    with pytest.raises(ValueError, match="no line profile"):
        grid.profile(arc)


def test_a_grid_without_arcs_is_the_lines_alone(tmp_path):
    raw = yaml.safe_load(DEFAULT_COLLECTION_GRID.read_text())
    raw.pop("arcs")
    path = tmp_path / "lines.yaml"
    path.write_text(yaml.safe_dump(raw))
    grid = CollectionGrid.load(path)
    assert grid.arcs is None and {r.kind for r in grid.executions()} == {LINE}


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(levels=[]), "levels"),
        (dict(levels=[0.5, 1.2]), "levels"),
        (dict(levels=[0.5, 0.5]), "differ"),
        (dict(reference_object="mug"), "reference_object"),
        (dict(calibrations_per_direction=2), "calibrations_per_direction"),
        (dict(executions_per_direction=0), "executions_per_direction"),
        (dict(goal=[0.75, 0.30, 0.20]), "start and goal"),
        (dict(objects=[]), "objects"),
    ],
)
def test_bad_arcs_are_refused_naming_the_field(tmp_path, change, words):
    raw = yaml.safe_load(DEFAULT_COLLECTION_GRID.read_text())
    raw["arcs"].update(change)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match=words):
        CollectionGrid.load(path)


def test_the_quick_grid_has_arcs_too():
    quick = CollectionGrid.load(CONFIG_DIR / "collection_quick.yaml")
    assert isinstance(quick.arcs, ArcSettings) and len(quick.arcs.levels) >= 2
    assert dataclasses.asdict(quick)["arcs"]["reference_object"] == "glass_coupon"  # saved with the manifest
