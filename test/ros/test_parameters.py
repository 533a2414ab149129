"""tray_transport.ros.parameters: a node's parameters declared from a settings dataclass, checked
against its metadata at start-up and at run time, and the settings object kept current.

Each node below is an rclpy node in a context of its own; nothing goes over DDS.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from tray_transport.ros import mic_capture_node, mock_ur5e_driver_node, planner_node, slip_detector_node, trainer_node
from tray_transport.ros.parameters import BadParameters, SettingsParameters, setting, specs

UNSAFE = "unsafe: a safety limit"


@dataclasses.dataclass
class Toy:
    rate: float = setting(10.0, "A rate", unit="Hz", low=1.0, high=100.0)
    count: int = setting(3, "A count", low=1, high=5)
    friction: float = setting(0.2, "A coefficient", low=0.0, high=2.0, low_exclusive=True)
    limit: float = setting(4.0, "A limit", unit="m/s", low=0.0, high=10.0, read_only=UNSAFE)
    gains: tuple[float, ...] = setting((0.5, 1.0), "Gains", low=0.0, high=1.0)
    name: str = setting("x", "A name")
    floor: float = setting(1.0, "Below rate", low=0.0, high=100.0)

    def __post_init__(self):
        if self.floor > self.rate:
            raise ValueError(f"floor {self.floor} must not exceed rate {self.rate}")


@pytest.fixture
def context():
    contexts = []

    def make(*args: str) -> rclpy.Context:
        context = rclpy.Context()
        rclpy.init(args=["--ros-args", *args], context=context)
        contexts.append(context)
        return context

    yield make
    for context in contexts:
        rclpy.shutdown(context=context)


def toy_node(context, *args: str, check=None) -> tuple[Node, SettingsParameters]:
    node = Node("toy", context=context(*args))
    return node, SettingsParameters(node, Toy, check=check)


def test_the_descriptors_carry_description_unit_range_and_why_read_only(context):
    node, _ = toy_node(context)
    rate = node.describe_parameter("rate")
    assert rate.description == "A rate [Hz]" and not rate.read_only
    assert [(r.from_value, r.to_value) for r in rate.floating_point_range] == [(1.0, 100.0)]
    assert rate.additional_constraints == "in [1, 100]; settable at run time"
    count = node.describe_parameter("count")
    assert [(r.from_value, r.to_value, r.step) for r in count.integer_range] == [(1, 5, 1)]
    assert node.describe_parameter("friction").additional_constraints.startswith("in (0, 2]")
    limit = node.describe_parameter("limit")
    assert limit.read_only and limit.additional_constraints == f"in [0, 10]; read-only: {UNSAFE}"
    node.destroy_node()


def test_run_time_changes_are_checked_and_taken_whole(context):
    node, parameters = toy_node(context)
    seen = []
    parameters.on_change(lambda settings, changed: seen.append((settings, changed)))
    before = parameters.settings
    refused = {
        "rate": 200.0,  # out of range (rclpy, from the descriptor)
        "count": 2.0,  # of another type
        "friction": 0.0,  # the excluded end of (0, 2]
        "limit": 5.0,  # read-only
        "gains": [0.5, 1.5],  # an element out of range
        "floor": 50.0,  # above rate: the dataclass's own check
    }
    for name, value in refused.items():
        (result,) = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful and result.reason, name
    assert parameters.settings is before and not seen
    assert (
        "friction must be a float in (0, 2], got 0.0"
        in node.set_parameters([Parameter("friction", value=0.0)])[0].reason
    )

    (result,) = node.set_parameters([Parameter("rate", value=50.0)])
    assert result.successful, result.reason
    (result,) = node.set_parameters([Parameter("floor", value=50.0)])  # allowed now that rate is 50
    assert result.successful, result.reason
    assert parameters.settings == dataclasses.replace(before, rate=50.0, floor=50.0)
    assert before.rate == 10.0, "the settings object a reader holds never changes under it"
    assert [changed for _, changed in seen] == [{"rate"}, {"floor"}]
    assert node.get_parameter("rate").value == 50.0
    # Atomically: one bad value refuses the others with it.
    results = node.set_parameters_atomically([Parameter("count", value=4), Parameter("friction", value=-1.0)])
    assert not results.successful and parameters.settings.count == 3
    node.destroy_node()


def test_the_nodes_check_refuses_a_combination(context):
    def check(settings: Toy) -> None:
        if settings.name == "forbidden":
            raise ValueError("name: not that one")

    node, parameters = toy_node(context, check=check)
    (result,) = node.set_parameters([Parameter("name", value="forbidden")])
    assert not result.successful and result.reason == "name: not that one"
    assert parameters.settings.name == "x"
    node.destroy_node()


@pytest.mark.parametrize(
    "args, message",
    [
        (("-p", "rate:=500.0"), r"rate must be a float in \[1, 100\], got 500.0"),
        (("-p", "rate:=5"), r"rate must be a float in \[1, 100\], got 5"),
        (("-p", "friction:=0.0"), r"friction must be a float in \(0, 2\], got 0.0"),
        (("-p", "gains:=[0.5, 2.0]"), r"gains must be a list of floats in \[0, 1\]"),
        (("-p", "floor:=20.0"), "floor 20.0 must not exceed rate 10.0"),
    ],
)
def test_start_up_values_the_node_cannot_use_raise_bad_parameters(context, args, message):
    with pytest.raises(BadParameters, match=message):
        toy_node(context, *args)


def test_start_up_values_are_taken(context):
    _, parameters = toy_node(context, "-p", "rate:=20.0", "-p", "gains:=[0.25, 0.75]", "-p", "limit:=2.0")
    assert parameters.settings == Toy(rate=20.0, gains=(0.25, 0.75), limit=2.0)


NODE_SETTINGS = {
    "mock_ur5e_driver": (mock_ur5e_driver_node.DriverSettings, {}),
    "planner": (planner_node.PlannerNodeSettings, {}),
    "planner (PlannerSettings)": (planner_node.PlannerSettings, planner_node.PLANNER_READ_ONLY),
    "slip_detector": (slip_detector_node.SlipDetectorSettings, {}),
    "trainer": (trainer_node.TrainerSettings, {}),
    "mic_capture": (mic_capture_node.MicCaptureSettings, {}),
}


@pytest.mark.parametrize("node", sorted(NODE_SETTINGS))
def test_every_number_has_a_range_and_every_read_only_a_reason(node):
    settings_type, read_only = NODE_SETTINGS[node]
    for spec in specs(settings_type, read_only):
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            assert spec.low is not None and spec.high is not None, f"{node}: {spec.name} has no range"
            assert math.isfinite(spec.low) and math.isfinite(spec.high)
        if spec.read_only:
            assert len(spec.read_only) > 20, f"{node}: {spec.name} is read-only without a reason"
        assert not spec.problem(spec.ros_default()), f"{node}: {spec.name}'s default is outside its own range"


def test_what_the_issue_asks_to_be_settable_is_and_the_safety_switches_are_not():
    planner = {s.name: s for s in specs(planner_node.PlannerSettings, planner_node.PLANNER_READ_ONLY)}
    own = {s.name: s for s in specs(planner_node.PlannerNodeSettings)}
    assert not planner["max_planning_time"].read_only and not planner["velocity_scale"].read_only
    assert not own["default_friction_model"].read_only
    assert own["models_dir"].read_only.startswith("unsafe")
    driver = {s.name: s for s in specs(mock_ur5e_driver_node.DriverSettings)}
    for name in ("check_joint_limits", "acceleration_limit", "reject_friction_violations", "friction_tolerance"):
        assert driver[name].read_only == mock_ur5e_driver_node.SAFETY, name
    # Settable: the simulation's own knobs (a push on the measured joints for tolerance tests, the fast mode's
    # pace), never a check of what the arm may do.
    assert sorted(n for n, s in driver.items() if not s.read_only) == [
        "fast_mode_steps_per_tick",
        "position_disturbance",
    ]
