"""The planning and physics rooms stay in modules and classes one can read (issue #15's limits)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "tray_transport"
MODULES = sorted(path for room in ("planning", "physics") for path in (PACKAGE / room).glob("*.py"))
MAX_MODULE_LINES = 400
MAX_CLASS_LINES = 200


@pytest.mark.parametrize("path", MODULES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_modules_and_classes_stay_within_their_limits(path):
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_MODULE_LINES, f"{path.name}: {len(text.splitlines())} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ClassDef):
            lines = node.end_lineno - node.lineno + 1
            assert lines <= MAX_CLASS_LINES, f"{path.name}: class {node.name} has {lines} lines"
