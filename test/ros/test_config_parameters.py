"""Every key of every config/*.yaml that configures a node (`<node>: ros__parameters:`) is declared
by that node with the file's value; the planner's settings also reach the planner object.

A key a node does not declare is silently ignored by ROS: its value never takes effect.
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
from tray_transport.ros.planner_node import PlannerNode

NODES = {  # node name -> (module, the line it prints once up)
    "planner": ("tray_transport.ros.planner_node", "serving /plan_transport"),
    "trainer": ("tray_transport.ros.trainer_node", "trainer up"),
    "slip_detector": ("tray_transport.ros.slip_detector_node", "slip detector up"),
    "mic_capture": ("tray_transport.ros.mic_capture_node", "mic capture up"),
    "mock_ur5e_driver": ("tray_transport.ros.mock_ur5e_driver_node", "mock ur5e driver up"),
}


def node_configs() -> list[tuple[str, str, dict]]:
    """(file name, node name, parameters) of every config/*.yaml holding `<node>: ros__parameters:`."""
    found = []
    for path in sorted(CONFIG_DIR.glob("*.yaml")):
        content = yaml.safe_load(path.read_text())
        if not isinstance(content, dict):
            continue
        for node, body in content.items():
            if isinstance(body, dict) and "ros__parameters" in body:
                found.append((path.name, node, body["ros__parameters"]))
    return found


CONFIGS = node_configs()


def test_the_node_configs_are_found_and_each_has_a_node():
    assert {"planner.yaml", "trainer.yaml", "slip_detector.yaml", "mic_capture.yaml", "mock_ur5e_driver.yaml"} <= {
        name for name, _, _ in CONFIGS
    }
    assert {node for _, node, _ in CONFIGS} <= set(NODES), "a config for a node this test does not know how to start"


def same(declared, configured) -> bool:
    if isinstance(configured, list):
        return list(declared) == configured
    return type(declared) is type(configured) and declared == configured


@pytest.mark.parametrize("file_name, node, parameters", CONFIGS, ids=[name for name, _, _ in CONFIGS])
def test_every_key_is_declared_with_the_files_value(ros_node, tmp_path, monkeypatch, file_name, node, parameters):
    module, ready = NODES[node]
    monkeypatch.setenv("HOME", str(tmp_path))  # '~' in the files: nothing of the real home is read or made
    process = NodeProcess.module(module, "--ros-args", "--params-file", str(CONFIG_DIR / file_name))
    try:
        process.wait_for_line(ready, timeout=60)
        names = sorted(parameters)
        listed = call_service(ros_node, ListParameters, f"/{node}/list_parameters", ListParameters.Request())
        declared = listed.result.names
        undeclared = sorted(set(names) - set(declared))
        assert not undeclared, f"{node} does not declare {undeclared} of {file_name}: their values never take effect"
        response = call_service(ros_node, GetParameters, f"/{node}/get_parameters", GetParameters.Request(names=names))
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
def planner_in_process(params_file):
    """A PlannerNode in a context of its own, initialised with `--params-file params_file`."""
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(params_file)], context=context)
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


def test_the_planner_gets_the_settings_of_its_file(tmp_path):
    """Every setting changed from its default in a copy of planner.yaml reaches node.planner.settings."""
    content = yaml.safe_load((CONFIG_DIR / "planner.yaml").read_text())
    changed = {field.name: other_value(field) for field in dataclasses.fields(PlannerSettings)}
    content["planner"]["ros__parameters"].update(changed)
    params_file = tmp_path / "planner.yaml"
    params_file.write_text(yaml.safe_dump(content))
    node, context = planner_in_process(params_file)
    try:
        for name, value in changed.items():
            got = getattr(node.planner.settings, name)
            assert (list(got) if isinstance(got, tuple) else got) == value, f"{name}: planner {got}, file {value}"
    finally:
        close(node, context)


def test_the_planner_declares_each_setting_with_its_description_and_range():
    node, context = planner_in_process(CONFIG_DIR / "planner.yaml")
    try:
        file_values = yaml.safe_load((CONFIG_DIR / "planner.yaml").read_text())["planner"]["ros__parameters"]
        for field in dataclasses.fields(PlannerSettings):
            descriptor = node.describe_parameter(field.name)
            assert descriptor.description == field.metadata["description"] and descriptor.read_only
            low, high = field.metadata["range"]
            ranges = list(descriptor.integer_range) + list(descriptor.floating_point_range)
            if low is not None:
                assert [(r.from_value, r.to_value) for r in ranges] == [(low, high)], field.name
            expected = file_values.get(field.name, field.default)  # the file overrides, else the default
            got = getattr(node.planner.settings, field.name)
            assert (tuple(expected) if isinstance(got, tuple) else expected) == got, field.name
    finally:
        close(node, context)


def test_a_setting_outside_its_range_keeps_the_planner_from_starting(tmp_path):
    content = yaml.safe_load((CONFIG_DIR / "planner.yaml").read_text())
    content["planner"]["ros__parameters"]["proximal_shrink"] = 2.0  # a factor that must shrink
    params_file = tmp_path / "planner.yaml"
    params_file.write_text(yaml.safe_dump(content))
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(params_file)], context=context)
    try:
        with pytest.raises(Exception, match="proximal_shrink"):
            PlannerNode(context=context)
    finally:
        rclpy.shutdown(context=context)
    with pytest.raises(ValueError, match="proximal_shrink"):
        PlannerSettings(proximal_shrink=2.0)
