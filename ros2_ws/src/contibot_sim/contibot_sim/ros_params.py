"""Declaring validated ROS parameters once: type, default, description, range, runtime.

Used by every contibot node. A value outside its range, of the wrong length or not
finite is refused with ``SetParametersResult(successful=False, reason=...)`` and the
old value stays; nothing is clamped silently.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class Spec:
    """One parameter.

    lo/hi bound each number (inclusive unless open_lo); length fixes an array's length
    (None: any, 0 allowed only with allow_empty); choices restrict a string.
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    runtime: bool = True
    length: int | None = None
    allow_empty: bool = False
    choices: tuple[str, ...] | None = None


def _kind(default: Any) -> Parameter.Type:
    if isinstance(default, bool):
        return Parameter.Type.BOOL
    if isinstance(default, int):
        return Parameter.Type.INTEGER
    if isinstance(default, float):
        return Parameter.Type.DOUBLE
    if isinstance(default, str):
        return Parameter.Type.STRING
    if isinstance(default, list) and (not default or isinstance(default[0], float)):
        return Parameter.Type.DOUBLE_ARRAY
    if isinstance(default, list) and isinstance(default[0], str):
        return Parameter.Type.STRING_ARRAY
    raise TypeError(f"unsupported default {default!r}")


def check(spec: Spec, value: Any) -> str:
    """'' when value is allowed, else the reason."""
    if spec.choices is not None and value not in spec.choices:
        return f"{spec.name} must be one of {list(spec.choices)}, got {value!r}"
    numbers: Sequence[Any]
    if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
        numbers = list(value)
        if spec.length is not None and len(numbers) != spec.length and not (spec.allow_empty and not numbers):
            allowed = f"{spec.length} values" + (" or none" if spec.allow_empty else "")
            return f"{spec.name} needs {allowed}, got {len(numbers)}"
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        numbers = [value]
    else:
        return ""
    for x in numbers:
        if isinstance(x, str):
            continue
        if not math.isfinite(x):
            return f"{spec.name} must be finite, got {x}"
        if spec.lo is not None and (x < spec.lo or (spec.open_lo and x == spec.lo)):
            sign = ">" if spec.open_lo else ">="
            return f"{spec.name} must be {sign} {spec.lo}, got {x}"
        if spec.hi is not None and x > spec.hi:
            return f"{spec.name} must be <= {spec.hi}, got {x}"
    return ""


def _descriptor(spec: Spec) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=spec.description, read_only=not spec.runtime,
                               dynamic_typing=False)
    is_number = isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool)
    if is_number and spec.lo is not None and spec.hi is not None and not spec.open_lo:
        if isinstance(spec.default, int):
            desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                            to_value=float(spec.hi), step=0.0)]
    if spec.choices is not None:
        desc.additional_constraints = f"one of {list(spec.choices)}"
    elif spec.lo is not None or spec.hi is not None:
        lo = "" if spec.lo is None else (f"> {spec.lo}" if spec.open_lo else f">= {spec.lo}")
        hi = "" if spec.hi is None else f"<= {spec.hi}"
        desc.additional_constraints = " and ".join(x for x in (lo, hi) if x)
    return desc


class ParameterSet:
    """Declares the specs on a node, checks every change, and keeps current values.

    ``on_change(name -> value)`` runs for an accepted set of changes and may still refuse
    them by returning a reason (e.g. a combination that is invalid).
    """

    def __init__(self, node: Node, specs: Sequence[Spec],
                 on_change: Callable[[dict[str, Any]], str] | None = None) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._on_change = on_change
        self.values: dict[str, Any] = {}
        for s in specs:
            try:
                param = node.declare_parameter(s.name, s.default, _descriptor(s))
            except InvalidParameterTypeException as exc:
                raise ValueError(f"parameter {s.name}: wrong type ({exc}); expected the type of "
                                 f"{s.default!r}") from None
            value = param.value
            reason = check(s, value)
            if reason:
                raise ValueError(reason)
            self.values[s.name] = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value
        node.add_on_set_parameters_callback(self._validate)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        changes: dict[str, Any] = {}
        for p in params:
            spec = self._specs.get(p.name)
            if spec is None:
                continue
            value = p.value
            if hasattr(value, "tolist"):
                value = value.tolist()
            elif isinstance(value, tuple):
                value = list(value)
            if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            reason = check(spec, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changes[p.name] = value
        if changes and self._on_change is not None:
            reason = self._on_change(changes)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        self.values.update(changes)
        return SetParametersResult(successful=True)
