"""The core stays in modules and classes one can read, and its model, physics and planning are typed.

Issue #15's limits: every module of the core (the rooms without ROS) at most 400 lines, every class
at most 200; every public function and method of model/, physics/ and planning/ annotated in all
its parameters and its return (ArrayLike where any array-like is taken).
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "tray_transport"
CORE = ("model", "physics", "planning", "hearing", "learning", "data", "sim", "view")
TYPED = ("model", "physics", "planning")
MODULES = sorted(path for room in CORE for path in (PACKAGE / room).glob("*.py"))
MAX_MODULE_LINES = 400
MAX_CLASS_LINES = 200


def module_id(path: Path) -> str:
    return f"{path.parent.name}/{path.name}"


@pytest.mark.parametrize("path", MODULES, ids=module_id)
def test_modules_and_classes_stay_within_their_limits(path):
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_MODULE_LINES, f"{path.name}: {len(text.splitlines())} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef):
            lines = node.end_lineno - node.lineno + 1
            assert lines <= MAX_CLASS_LINES, f"{path.name}: class {node.name} has {lines} lines"


def unannotated(tree: ast.Module) -> list[str]:
    """The public functions and methods (of public classes) missing a parameter or return annotation."""
    missing = []

    def visit(body, owner=""):
        for node in body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                visit(node.body, f"{node.name}.")
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                if node.name.startswith("_") and node.name not in ("__init__", "__call__"):
                    continue
                arguments = node.args.posonlyargs + node.args.args + node.args.kwonlyargs
                arguments += [a for a in (node.args.vararg, node.args.kwarg) if a is not None]
                bare = [a.arg for a in arguments if a.arg not in ("self", "cls") and a.annotation is None]
                if bare or (node.returns is None and node.name != "__init__"):
                    missing.append(f"{owner}{node.name}" + (f" ({', '.join(bare)})" if bare else " (return)"))

    visit(tree.body)
    return missing


@pytest.mark.parametrize("path", [p for p in MODULES if p.parent.name in TYPED], ids=module_id)
def test_the_public_api_is_annotated(path):
    missing = unannotated(ast.parse(path.read_text()))
    assert not missing, f"{module_id(path)}: not annotated: {missing}"


def test_the_annotation_check_sees_a_bare_parameter_and_return():
    tree = ast.parse("def f(x, y: int) -> int: ...\nclass C:\n    def g(self, z: int): ...\n    def _h(self, w): ...")
    assert unannotated(tree) == ["f (x)", "C.g (return)"]
