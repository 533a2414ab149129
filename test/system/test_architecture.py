"""The rooms of tray_transport and what each may import, checked over its folders.

Every module lies in a room: a folder of tray_transport (model, physics, planning, hearing,
learning, data, sim, view, ros, apps) or resources.py. The core (every room but ros and apps) imports
no rclpy and no ROS message package, by its import statements (lazy ones included) and by
importing it (rclpy stays out of sys.modules). Outside sim/, only the modules in SIM_USERS import
the simulator. A room imports only the rooms it may (MAY_IMPORT: the core never imports ros or
apps), and the rooms' imports of each other form no cycle, nor do the modules' top-level imports.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "tray_transport"
CORE = ("resources", "model", "physics", "planning", "hearing", "learning", "data", "sim", "view")
ROOMS = (*CORE, "ros", "apps")
# The rooms each room may import besides itself.
MAY_IMPORT = {
    "resources": set(),
    "model": {"resources"},
    "physics": {"resources", "model"},
    "planning": {"resources", "model", "physics"},
    "data": {"resources", "model", "physics"},
    "hearing": {"resources", "model", "physics", "data"},
    "learning": {"resources", "model", "physics", "data"},
    "sim": {"resources", "model", "physics"},
    "view": {"resources", "model", "physics"},
    "ros": {"resources", "model", "physics", "planning", "hearing", "learning", "data", "sim", "view"},
    "apps": {"resources", "model", "physics", "planning", "hearing", "learning", "data", "sim", "view", "ros"},
}
# The modules outside sim/ that import the simulator, and why.
SIM_USERS = {
    "tray_transport.ros.mock_ur5e_driver_node": "the mock driver runs the simulated workcell behind its ROS interface",
    "tray_transport.apps.demo_protocol": "the demo grades the learned alpha against the simulator's alpha_true",
}
# The ROS client library and interface packages: none of them in the core.
ROS_PACKAGE = re.compile(r"^(rclpy|rmw\w*|rosidl\w*|launch|launch_ros|\w+_msgs|\w+_interfaces)$")


def module_name(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def room(module: str) -> str | None:
    """The room of a tray_transport module (None for the package itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def imports(module: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, at module level) for every import statement of `module`.

    `from tray_transport.x import y` counts as an import of tray_transport.x.y when that is a
    module, else of tray_transport.x; relative imports are resolved against the package.
    """
    path = MODULES[module]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    top_level = {id(node) for node in tree.body}
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno, id(node) in top_level) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            for alias in node.names:
                name = f"{base}.{alias.name}"
                found.append((name if name in MODULES else base, node.lineno, id(node) in top_level))
    return found


def own_imports(module: str, module_level_only: bool = False) -> set[str]:
    return {
        name
        for name, _, top in imports(module)
        if name.split(".")[0] == "tray_transport" and name in MODULES and (top or not module_level_only)
    }


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """A cycle of the directed graph as [a, b, ..., a], or [] if it has none."""
    state, stack = {}, []

    def visit(node: str) -> list[str]:
        state[node] = "open"
        stack.append(node)
        for successor in sorted(graph.get(node, ())):
            if state.get(successor) == "open":
                return stack[stack.index(successor) :] + [successor]
            if successor not in state:
                cycle = visit(successor)
                if cycle:
                    return cycle
        state[node] = "done"
        stack.pop()
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


def test_every_module_lies_in_a_room():
    assert len(MODULES) > 40, MODULES  # the walk found the package
    outside = [m for m in MODULES if m != "tray_transport" and room(m) not in ROOMS]
    assert not outside, f"modules outside the rooms {ROOMS}: {outside}"
    for name in ROOMS:
        assert f"tray_transport.{name}" in MODULES, f"room {name} is missing"


@pytest.mark.parametrize("name", CORE)
def test_the_core_imports_no_ros_package(name):
    found = [
        f"{MODULES[m].relative_to(REPO)}:{line} imports {imported}"
        for m in MODULES
        if room(m) == name
        for imported, line, _ in imports(m)
        if ROS_PACKAGE.match(imported.split(".")[0])
    ]
    assert not found, "\n".join(found)


def test_importing_the_core_loads_no_rclpy():
    core = [m for m in MODULES if room(m) in CORE]
    # Imported one after another: the first module after whose import rclpy is loaded pulled it in.
    code = (
        "import importlib, sys\n"
        f"for name in {core!r}:\n"
        "    importlib.import_module(name)\n"
        "    if 'rclpy' in sys.modules:\n"
        "        print(name)\n"
        "        break\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "", f"importing {result.stdout.strip()} loads rclpy"


def test_only_the_sim_users_outside_sim_import_the_simulator():
    users = {m for m in MODULES if room(m) != "sim" and any(i.startswith("tray_transport.sim") for i in own_imports(m))}
    assert users == set(SIM_USERS), f"outside sim/, {sorted(users)} import tray_transport.sim; allowed: {SIM_USERS}"


def test_each_room_imports_only_the_rooms_it_may():
    found = [
        f"{MODULES[m].relative_to(REPO)}:{line} ({room(m)}) imports {imported} ({room(imported)})"
        for m in MODULES
        if room(m)
        for imported, line, _ in imports(m)
        if imported.startswith("tray_transport.") and room(imported) not in MAY_IMPORT[room(m)] | {room(m)}
    ]
    assert not found, "\n".join(found)


def test_the_allowed_imports_between_rooms_form_no_cycle():
    assert find_cycle(MAY_IMPORT) == []
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]  # the check itself


def test_the_rooms_and_modules_import_each_other_without_cycles():
    rooms = {}
    for m in (m for m in MODULES if room(m)):
        rooms.setdefault(room(m), set()).update(room(i) for i in own_imports(m) if room(i) not in (None, room(m)))
    assert find_cycle(rooms) == [], "the rooms import each other in a cycle"
    modules = {m: own_imports(m, module_level_only=True) - {m} for m in MODULES}
    # A module imports its package's __init__ first; only cycles through module bodies count.
    modules = {m: {i for i in deps if not m.startswith(i + ".")} for m, deps in modules.items()}
    assert find_cycle(modules) == [], "modules import each other at module level in a cycle"


def test_each_node_module_is_the_executable_of_its_name():
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    scripts = next(
        ast.literal_eval(value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Dict)
        for key, value in zip(node.keys, node.values)
        if isinstance(key, ast.Constant) and key.value == "console_scripts"
    )
    entries = dict(entry.replace(" ", "").split("=") for entry in scripts)
    nodes = sorted(path.stem for path in (PACKAGE / "ros").glob("*_node.py"))
    assert nodes == sorted(name for name in entries if name.endswith("_node")), entries
    for name in nodes:
        assert entries[name] == f"tray_transport.ros.{name}:main"
    assert entries["tray-transport"] == "tray_transport.apps.cli:main"
