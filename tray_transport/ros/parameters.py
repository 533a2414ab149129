"""A node's ROS parameters from a settings dataclass: one source of truth for each node's settings.

Each field of the dataclass is one parameter: its name, its default (the parameter's type), and
in its metadata what the parameter descriptor says and what a value is checked against:

    description    what it means (str; planning.settings.PlannerSettings's fields carry it too)
    range          (low, high), closed; None at an end: unbounded there (PlannerSettings: the same)
    unit           appended to the description, e.g. "s", "rad/s^2" (optional)
    low_exclusive  True: low itself is refused, the range is (low, high] (optional)
    read_only      why the value cannot change at run time; absent or "": settable (optional)

`setting()` makes such a field. `SettingsParameters` declares a node's parameters from a
dataclass (ranges as FloatingPointRange/IntegerRange, read_only with its reason in
additional_constraints), builds the settings object from the declared values (the dataclass's
own checks, e.g. __post_init__, run too), and keeps it current: a run-time change is checked by
rclpy against the descriptor (read-only, type, range), then against the same metadata and by
building the new settings object (and the node's `check`), and only then taken; a refused change
answers its reason and leaves the settings as they were. Values a node cannot start with raise
BadParameters, which `runner.run_node` turns into a fatal log line "bad parameters: ..." and exit
status 2.

Read-only is for what a run-time change would make unsafe (a safety limit or switch of the
driver) or meaningless (a value consumed at start-up: a topic name, a QoS depth, a timer
period, a file or folder opened, a model built); everything a node reads on each use is
settable.
"""

from __future__ import annotations

import array
import dataclasses
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

FIXED_AT_START = "fixed at start-up"  # the start of every `meaningless` reason below


class BadParameters(ValueError):
    """A parameter value the node cannot start with; the message names the parameter and says why."""


def setting(
    default,
    description: str,
    *,
    unit: str = "",
    low=None,
    high=None,
    low_exclusive: bool = False,
    read_only: str = "",
) -> Any:
    """A settings dataclass field: its default and the metadata its parameter is declared and checked with.

    read_only: why the value cannot change at run time ("" = settable). A list-valued setting
    has a tuple default; low/high then bound each element.
    """
    metadata = {"description": description, "range": (low, high)}
    if unit:
        metadata["unit"] = unit
    if low_exclusive:
        metadata["low_exclusive"] = True
    if read_only:
        metadata["read_only"] = read_only
    return dataclasses.field(default=default, metadata=metadata)


def _kind(default) -> str:
    if isinstance(default, bool):
        return "a boolean"
    if isinstance(default, int):
        return "an integer"
    if isinstance(default, float):
        return "a float"
    if isinstance(default, str):
        return "a string"
    if isinstance(default, tuple) and default and all(isinstance(x, float) for x in default):
        return "a list of floats"
    raise TypeError(f"no ROS parameter type for the default {default!r}")


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One parameter as a settings field describes it."""

    name: str
    default: Any
    description: str
    unit: str = ""
    low: float | int | None = None
    high: float | int | None = None
    low_exclusive: bool = False
    read_only: str = ""  # why it is read-only; "" = settable at run time

    @classmethod
    def of(cls, field: dataclasses.Field, read_only: str | None = None) -> ParameterSpec:
        """The spec of a settings field; read_only (a reason) overrides the field's own, if given."""
        metadata = field.metadata
        low, high = metadata.get("range", (None, None))
        return cls(
            name=field.name,
            default=field.default,
            description=metadata["description"],
            unit=metadata.get("unit", ""),
            low=low,
            high=high,
            low_exclusive=metadata.get("low_exclusive", False),
            read_only=metadata.get("read_only", "") if read_only is None else read_only,
        )

    @property
    def kind(self) -> str:
        return _kind(self.default)

    def range_text(self) -> str:
        """ "in [low, high]" (or "(low, high]", ">= low", "<= high"); "" without a range."""
        if self.low is not None and self.high is not None:
            return f"in {'(' if self.low_exclusive else '['}{self.low:g}, {self.high:g}]"
        if self.low is not None:
            return f"{'>' if self.low_exclusive else '>='} {self.low:g}"
        if self.high is not None:
            return f"<= {self.high:g}"
        return ""

    def ros_default(self):
        return list(self.default) if isinstance(self.default, tuple) else self.default

    def descriptor(self) -> ParameterDescriptor:
        """Description (with the unit), range, read-only flag and, in additional_constraints, the range
        in words and why the parameter is read-only or that it is settable at run time."""
        description = f"{self.description} [{self.unit}]" if self.unit else self.description
        constraints = [c for c in (self.range_text(),) if c]
        constraints.append(f"read-only: {self.read_only}" if self.read_only else "settable at run time")
        descriptor = ParameterDescriptor(
            description=description, additional_constraints="; ".join(constraints), read_only=bool(self.read_only)
        )
        if self.low is not None and self.high is not None and not isinstance(self.default, (bool, tuple)):
            if isinstance(self.default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high), step=1)]
            else:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)
                ]
        return descriptor

    def problem(self, value) -> str:
        """Why `value` (as ROS gives it) is not a valid value of this parameter; "" when it is."""
        refused = f"{self.name} must be {self.kind}{' ' + self.range_text() if self.range_text() else ''}"
        if isinstance(self.default, tuple):
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | array.array):
                return f"{refused}, got {value!r}"
            elements = list(value)
            if not all(isinstance(x, float) and not isinstance(x, bool) for x in elements):
                return f"{refused}, got {elements!r}"
        elif type(value) is not type(self.default):
            return f"{refused}, got {value!r}"
        else:
            elements = [value]
        if isinstance(self.default, str | bool):
            return ""
        for x in elements:
            if isinstance(x, float) and not math.isfinite(x):
                return f"{refused}, got {value!r}"
            if self.low is not None and (x < self.low or (self.low_exclusive and x == self.low)):
                return f"{refused}, got {value!r}"
            if self.high is not None and x > self.high:
                return f"{refused}, got {value!r}"
        return ""

    def python_value(self, value):
        """The settings field's value of a ROS parameter value (a list becomes the field's tuple)."""
        return tuple(float(x) for x in value) if isinstance(self.default, tuple) else value


def specs(settings_type: type, read_only: Mapping[str, str] | None = None) -> list[ParameterSpec]:
    """The parameter specs of a settings dataclass, in field order; `read_only` overrides reasons by name."""
    overrides = dict(read_only or {})
    found = [ParameterSpec.of(f, overrides.pop(f.name, None)) for f in dataclasses.fields(settings_type)]
    if overrides:
        raise ValueError(f"read_only names settings {settings_type.__name__} lacks: {sorted(overrides)}")
    return found


class SettingsParameters:
    """The parameters of one settings dataclass on a node, and the settings object built from them.

    `settings` is the current settings object: replaced as a whole (never changed in place) when
    a run-time change is taken, so a reader that takes it once per use sees one consistent set.
    check(settings) may raise ValueError to refuse a combination the node cannot use;
    listeners added with `on_change` are called with (settings, names changed) after a change.
    """

    def __init__(
        self,
        node: Node,
        settings_type: type,
        *,
        read_only: Mapping[str, str] | None = None,
        check: Callable[[Any], None] | None = None,
    ):
        self.node, self.settings_type, self._check = node, settings_type, check
        self.specs = {spec.name: spec for spec in specs(settings_type, read_only)}
        self._lock = threading.Lock()
        self._listeners: list[Callable[[Any, set[str]], None]] = []
        values = {}
        for spec in self.specs.values():
            try:
                parameter = node.declare_parameter(spec.name, spec.ros_default(), spec.descriptor())
            except (InvalidParameterValueException, InvalidParameterTypeException) as error:
                given = getattr(error, "parameter", None)
                raise BadParameters(self._startup_problem(spec) or f"{spec.name}: {error}") from given
            problem = spec.problem(parameter.value)
            if problem:
                raise BadParameters(problem)
            values[spec.name] = spec.python_value(parameter.value)
        try:
            self.settings = self._build(values)
        except ValueError as error:
            raise BadParameters(str(error)) from error
        self._values = values
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._take)

    def _startup_problem(self, spec: ParameterSpec) -> str:
        """Why the value given for `spec` at start-up (parameter overrides) was refused by rclpy."""
        override = self.node._parameter_overrides.get(spec.name)  # rclpy keeps the command line's and files' here
        return spec.problem(override.value) if override is not None else ""

    def _build(self, values: Mapping[str, Any]):
        settings = self.settings_type(**values)
        if self._check is not None:
            self._check(settings)
        return settings

    def on_change(self, listener: Callable[[Any, set[str]], None]) -> None:
        """Call listener(settings, names changed) after each run-time change taken."""
        self._listeners.append(listener)

    def _changes(self, parameters) -> dict[str, Any]:
        return {p.name: p.value for p in parameters if p.name in self.specs}

    def _validate(self, parameters) -> SetParametersResult:
        """on-set callback: refuse, with the reason, a change the settings cannot take."""
        changes = self._changes(parameters)
        if not changes:
            return SetParametersResult(successful=True)
        for name, value in changes.items():
            problem = self.specs[name].problem(value)
            if problem:
                return SetParametersResult(successful=False, reason=problem)
        try:
            with self._lock:
                values = dict(self._values)
            self._build(values | {n: self.specs[n].python_value(v) for n, v in changes.items()})
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _take(self, parameters) -> None:
        """post-set callback: the change passed every check; build the settings with it and tell the listeners."""
        changes = self._changes(parameters)
        if not changes:
            return
        with self._lock:
            self._values = self._values | {n: self.specs[n].python_value(v) for n, v in changes.items()}
            self.settings = self.settings_type(**self._values)  # as checked in _validate
            settings = self.settings
        for listener in self._listeners:
            listener(settings, set(changes))


def parameter_table(settings_type: type, read_only: Mapping[str, str] | None = None) -> list[dict[str, str]]:
    """Rows (name, default, range, run time) of a settings dataclass, for documentation."""
    return [
        {
            "name": spec.name,
            "default": repr(list(spec.default)) if isinstance(spec.default, tuple) else repr(spec.default),
            "unit": spec.unit,
            "range": spec.range_text(),
            "run time": f"read-only: {spec.read_only}" if spec.read_only else "settable",
        }
        for spec in specs(settings_type, read_only)
    ]


def file_parameters(path) -> dict[str, Any]:
    """The parameters a node parameter file (config/*.yaml, keyed `/**`: any node, any namespace) sets."""
    import yaml

    with open(path, encoding="utf-8") as stream:
        return yaml.safe_load(stream)["/**"]["ros__parameters"]
