"""The launch files (for full ROS installs; `launch` is not on the registry) against what we install.

Each file is run with stand-ins for launch/launch_ros that record the actions: every Node must
name an executable this package installs, parameter files that exist in config/ keyed `/**`
(they apply to the node whatever its name and namespace: a file keyed by the bare node name
stops applying under a namespace), only parameters that file declares, and the namespace of
the file's `namespace` argument (default: the root).
"""

import ast
import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILES = sorted((REPO / "launch").glob("*.launch.py"))


class Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def console_scripts() -> set[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    scripts = next(
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Dict) and any(isinstance(k, ast.Constant) and k.value == "console_scripts" for k in n.keys)
    )
    entries = ast.literal_eval(scripts.values[0])
    return {entry.split("=")[0].strip() for entry in entries}


@pytest.fixture
def stand_ins(monkeypatch):
    modules = {}
    for name in (
        "launch",
        "launch.actions",
        "launch.conditions",
        "launch.launch_description_sources",
        "launch.substitutions",
        "launch_ros",
        "launch_ros.actions",
        "launch_ros.parameter_descriptions",
        "ament_index_python",
        "ament_index_python.packages",
    ):
        modules[name] = types.ModuleType(name)
        monkeypatch.setitem(sys.modules, name, modules[name])
    modules["launch"].LaunchDescription = lambda actions: list(actions)
    for module, names in {
        "launch.actions": ("DeclareLaunchArgument", "IncludeLaunchDescription"),
        "launch.conditions": ("IfCondition",),
        "launch.launch_description_sources": ("PythonLaunchDescriptionSource",),
        "launch.substitutions": ("LaunchConfiguration",),
        "launch_ros.actions": ("Node",),
        "launch_ros.parameter_descriptions": ("ParameterValue",),
    }.items():
        for name in names:
            setattr(modules[module], name, type(name, (Recorded,), {}))
    shares = {"tray_transport": str(REPO), "ur_robot_driver": "/opt/ros/jazzy/share/ur_robot_driver"}
    modules["ament_index_python.packages"].get_package_share_directory = shares.__getitem__


def actions_of(path: Path) -> list:
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


@pytest.mark.parametrize("path", LAUNCH_FILES, ids=[p.name for p in LAUNCH_FILES])
def test_nodes_name_installed_executables_and_their_config(stand_ins, path):
    nodes = [a for a in actions_of(path) if type(a).__name__ == "Node"]
    assert nodes, f"{path.name} starts no node"
    for node in nodes:
        kwargs = node.kwargs
        assert kwargs["package"] == "tray_transport"
        assert kwargs["executable"] in console_scripts(), kwargs["executable"]
        files = [p for p in kwargs.get("parameters", []) if isinstance(p, str)]
        overrides = {k: v for p in kwargs.get("parameters", []) if isinstance(p, dict) for k, v in p.items()}
        declared = set()
        for file in files:
            assert Path(file).is_file(), file
            content = yaml.safe_load(Path(file).read_text())
            assert list(content) == ["/**"], f"{file} is keyed {list(content)}: only '/**' applies in any namespace"
            declared |= set(content["/**"]["ros__parameters"])
        unknown = set(overrides) - declared - {"use_sim_time"}
        assert not unknown, f"{path.name}: {kwargs['name']} given parameters its config lacks: {unknown}"
        namespace = kwargs.get("namespace")
        assert type(namespace).__name__ == "LaunchConfiguration" and namespace.args == ("namespace",), kwargs
    arguments = {a.args[0]: a.kwargs for a in actions_of(path) if type(a).__name__ == "DeclareLaunchArgument"}
    assert arguments["namespace"]["default_value"] == "", f"{path.name}: no namespace argument defaulting to the root"


def test_the_ur_workcell_includes_ur_robot_driver_for_a_ur5e(stand_ins):
    actions = actions_of(REPO / "launch" / "workcell_ur.launch.py")
    (include,) = [a for a in actions if type(a).__name__ == "IncludeLaunchDescription"]
    assert include.args[0].args[0].endswith("ur_robot_driver/launch/ur_control.launch.py")
    arguments = {
        a.args[0]: a.kwargs.get("default_value") for a in actions if type(a).__name__ == "DeclareLaunchArgument"
    }
    assert arguments["ur_type"] == "ur5e" and "robot_ip" in arguments
    executables = {a.kwargs["executable"] for a in actions if type(a).__name__ == "Node"}
    assert executables == {
        "mic_capture_node",
        "slip_detector_node",
        "trainer_node",
        "planner_node",
        "transport_executor_node",
    }


@pytest.mark.parametrize("name", ["workcell_ur.launch.py", "workcell_mock.launch.py"])
def test_the_controllers_trajectory_topic_is_an_argument_relative_by_default(stand_ins, name):
    """ur_robot_driver's controller can be another (or remapped): the detector (and the mock) listen to the
    `trajectory_topic` argument, by default the scaled controller's relative name."""
    actions = actions_of(REPO / "launch" / name)
    arguments = {a.args[0]: a.kwargs for a in actions if type(a).__name__ == "DeclareLaunchArgument"}
    assert arguments["trajectory_topic"]["default_value"] == "scaled_joint_trajectory_controller/joint_trajectory"
    listeners = {
        a.kwargs["name"]
        for a in actions
        if type(a).__name__ == "Node"
        for p in a.kwargs["parameters"]
        if isinstance(p, dict)
        and type(p.get("trajectory_topic")).__name__ == "LaunchConfiguration"
        and p["trajectory_topic"].args == ("trajectory_topic",)
    }
    assert listeners == ({"slip_detector", "mock_ur5e_driver"} if "mock" in name else {"slip_detector"})
