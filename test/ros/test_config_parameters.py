"""Every key of every config/*.yaml that configures a node is declared by that node with the file's
value, under a namespace and a node name of its own too; the planner's settings also reach the planner
object, and its descriptors carry the settings' descriptions, ranges and read-only reasons.

A key a node does not declare is silently ignored by ROS: its value never takes effect. The node
files are keyed `/**` (every node, any namespace): a file keyed by the bare node name applies only
to that node in the root namespace, and under `-r __ns:=/cellN` its values silently do not apply.
"""

import dataclasses

import pytest
import rclpy
import yaml
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python

from helpers.ros import NodeProcess
from ros.test_trainer_node import call_service
from tray_transport.planning import PlannerSettings
from tray_transport.resources import CONFIG_DIR
from tray_transport.ros.parameters import ParameterSpec, file_parameters
from tray_transport.ros.planner_node import PLANNER_READ_ONLY, PlannerNode

NODES = {  # config file -> (node name, module, the line it prints once up)
    "planner.yaml": ("planner", "tray_transport.ros.planner_node", "serving /"),
    "trainer.yaml": ("trainer", "tray_transport.ros.trainer_node", "trainer up"),
    "slip_detector.yaml": ("slip_detector", "tray_transport.ros.slip_detector_node", "slip detector up"),
    "mic_capture.yaml": ("mic_capture", "tray_transport.ros.mic_capture_node", "mic capture up"),
    "mock_ur5e_driver.yaml": ("mock_ur5e_driver", "tray_transport.ros.mock_ur5e_driver_node", "mock ur5e driver up"),
}
NAMESPACE = "/cfg_cell"


def node_configs() -> list[tuple[str, dict]]:
    """(file name, parameters) of every config/*.yaml that holds ROS parameters (`<key>: ros__parameters:`)."""
    found = []
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        content = yaml.safe_load(path.read_text())
        if isinstance(content, dict) and any(
            isinstance(body, dict) and "ros__parameters" in body for body in content.values()
        ):
            found.append((path.name, content))
    return found


CONFIGS = node_configs()


def test_the_node_configs_are_found_and_keyed_for_any_namespace():
    assert {name for name, _ in CONFIGS} == set(NODES), "a config for a node this test does not know how to start"
    for name, content in CONFIGS:
        assert list(content) == ["/**"], f"{name} is keyed {list(content)}: only '/**' applies in any namespace"
        assert file_parameters(CONFIG_DIR / name) == content["/**"]["ros__parameters"]


def same(declared, configured) -> bool:
    if isinstance(configured, list):
        return list(declared) == configured
    return type(declared) is type(configured) and declared == configured


@pytest.mark.parametrize("file_name", sorted(NODES))
def test_every_key_is_declared_with_the_files_value(ros_node, tmp_path, monkeypatch, file_name):
    """Under a namespace, with the node renamed: the `/**` file applies all the same."""
    _, module, ready = NODES[file_name]
    parameters = file_parameters(CONFIG_DIR / file_name)
    node = f"{NAMESPACE}/renamed_{NODES[file_name][0]}"
    monkeypatch.setenv("HOME", str(tmp_path))  # '~' in the files: nothing of the real home is read or made
    process = NodeProcess.module(
        module,
        "--ros-args",
        "-r",
        f"__ns:={NAMESPACE}",
        "-r",
        f"__node:=renamed_{NODES[file_name][0]}",
        "--params-file",
        str(CONFIG_DIR / file_name),
    )
    try:
        process.wait_for_line(ready, timeout=60)
        names = sorted(parameters)
        listed = call_service(ros_node, ListParameters, f"{node}/list_parameters", ListParameters.Request())
        declared = listed.result.names
        undeclared = sorted(set(names) - set(declared))
        assert not undeclared, f"{node} does not declare {undeclared} of {file_name}: their values never take effect"
        response = call_service(ros_node, GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names))
        assert len(response.values) == len(names)
        assert all(value.type != ParameterType.PARAMETER_NOT_SET for value in response.values)
        wrong = {
            name: (parameter_value_to_python(value), parameters[name])
            for name, value in zip(names, response.values)
            if not same(parameter_value_to_python(value), parameters[name])
        }
        assert not wrong, f"{node}'s parameters differ from {file_name} (declared, file): {wrong}"
    finally:
        assert process.stop() == 0, f"{node} did not exit cleanly"


# The planner's settings reach the planner --------------------------------------------------------------
def planner_in_process(params_file, namespace=""):
    """A PlannerNode in a context of its own, initialised with `--params-file params_file` (in `namespace`)."""
    context = rclpy.Context()
    remap = ["-r", f"__ns:={namespace}"] if namespace else []
    rclpy.init(args=["--ros-args", *remap, "--params-file", str(params_file)], context=context)
    return PlannerNode(context=context), context


def close(node, context):
    node.destroy_node()
    rclpy.shutdown(context=context)


def other_value(field: dataclasses.Field):
    """A valid value of the setting other than its default."""
    default, (low, high) = field.default, field.metadata["range"]
    if isinstance(default, tuple):
        return list(default[:-1]) or [0.5]
    if isinstance(default, int):
        return default + 1 if default + 1 <= high else default - 1
    changed = default * 1.5 if default != 0 else (low + high) / 2
    return changed if changed <= high else (default + low) / 2


def planner_file(tmp_path, **changes):
    content = yaml.safe_load((CONFIG_DIR / "planner.yaml").read_text())
    content["/**"]["ros__parameters"].update(changes)
    params_file = tmp_path / "planner.yaml"
    params_file.write_text(yaml.safe_dump(content))
    return params_file


@pytest.mark.parametrize("namespace", ["", "/cell7"])
def test_the_planner_gets_the_settings_of_its_file(tmp_path, namespace):
    """Every setting changed from its default in a copy of planner.yaml reaches node.planner.settings, in the
    root namespace and under /cell7 (a file keyed `planner:` does not apply to /cell7/planner)."""
    changed = {field.name: other_value(field) for field in dataclasses.fields(PlannerSettings)}
    node, context = planner_in_process(planner_file(tmp_path, **changed), namespace)
    try:
        assert node.get_fully_qualified_name() == f"{namespace}/planner"
        for name, value in changed.items():
            got = getattr(node.planner.settings, name)
            assert (list(got) if isinstance(got, tuple) else got) == value, f"{name}: planner {got}, file {value}"
    finally:
        close(node, context)


def test_the_planner_declares_each_setting_with_its_description_range_and_whether_it_is_settable():
    node, context = planner_in_process(CONFIG_DIR / "planner.yaml")
    try:
        file_values = file_parameters(CONFIG_DIR / "planner.yaml")
        for field in dataclasses.fields(PlannerSettings):
            descriptor = node.describe_parameter(field.name)
            unit = field.metadata.get("unit")
            assert descriptor.description == field.metadata["description"] + (f" [{unit}]" if unit else "")
            reason = PLANNER_READ_ONLY.get(field.name)
            assert descriptor.read_only == bool(reason), field.name
            assert (f"read-only: {reason}" if reason else "settable at run time") in descriptor.additional_constraints
            low, high = field.metadata["range"]
            ranges = list(descriptor.integer_range) + list(descriptor.floating_point_range)
            if low is not None:
                assert [(r.from_value, r.to_value) for r in ranges] == [(low, high)], field.name
                assert ParameterSpec.of(field).range_text() in descriptor.additional_constraints
            expected = file_values.get(field.name, field.default)  # the file overrides, else the default
            got = getattr(node.planner.settings, field.name)
            assert (tuple(expected) if isinstance(got, tuple) else expected) == got, field.name
    finally:
        close(node, context)


def test_a_setting_outside_its_range_keeps_the_planner_from_starting(tmp_path):
    params_file = planner_file(tmp_path, proximal_shrink=2.0)  # a factor that must shrink
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(params_file)], context=context)
    try:
        with pytest.raises(Exception, match=r"proximal_shrink must be a float in \[0.01, 1\], got 2.0"):
            PlannerNode(context=context)
    finally:
        rclpy.shutdown(context=context)
    with pytest.raises(ValueError, match="proximal_shrink"):
        PlannerSettings(proximal_shrink=2.0)
