"""Declaring validated ROS parameters once: type, default, description, range, runtime.

Used by every contibot node. A value outside its range, of the wrong length, not
finite or of the wrong type is refused with ``SetParametersResult(successful=False,
reason=...)``, the reason naming the parameter, and the old value stays; nothing is
clamped or converted silently.

Who refuses what (rclpy checks the descriptor before any on-set callback runs):

- read-only (``runtime=False``): rclpy, "Trying to set a read-only parameter: NAME.";
- a scalar outside a closed range (``lo``..``hi``, NaN and Inf included): rclpy, from
  the descriptor's range, "Parameter NAME out of range ...";
- the wrong type: rclpy would say "Wrong parameter type, expected 'Type.DOUBLE' got
  'Type.STRING'" without naming the parameter, so a pre-set callback catches it first
  (for every declared parameter of the node, rclpy's own ``use_sim_time`` included) and
  the on-set callback refuses it with a reason that names it;
- everything else (open ranges, arrays, lengths, choices, combinations): ``check`` and
  the node's ``on_change``.
"""
from __future__ import annotations

import re
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from contibot_common.params import Spec, check  # noqa: F401 (re-exported)

TYPE_NAMES = {
    Parameter.Type.NOT_SET: "not set", Parameter.Type.BOOL: "a bool",
    Parameter.Type.INTEGER: "an integer", Parameter.Type.DOUBLE: "a double",
    Parameter.Type.STRING: "a string", Parameter.Type.BYTE_ARRAY: "a byte array",
    Parameter.Type.BOOL_ARRAY: "a bool array", Parameter.Type.INTEGER_ARRAY: "an integer array",
    Parameter.Type.DOUBLE_ARRAY: "a double array", Parameter.Type.STRING_ARRAY: "a string array",
}
ARRAY_TYPES = (Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY, Parameter.Type.INTEGER_ARRAY,
               Parameter.Type.DOUBLE_ARRAY, Parameter.Type.STRING_ARRAY)


def type_reason(name: str, expected: Parameter.Type, param: Parameter) -> str:
    """Why ``param`` cannot be set on a parameter declared as ``expected``."""
    if param.type_ == Parameter.Type.NOT_SET:
        return f"{name} cannot be unset (it is {TYPE_NAMES[expected]}; give a value)"
    value = param.value
    if hasattr(value, "tolist"):
        value = value.tolist()
    text = f"{name} is {TYPE_NAMES[expected]}; got {TYPE_NAMES[param.type_]} ({value!r})"
    if expected == Parameter.Type.DOUBLE and param.type_ == Parameter.Type.INTEGER:
        text += f": write {float(value)!r}"
    elif expected == Parameter.Type.DOUBLE_ARRAY and param.type_ == Parameter.Type.INTEGER_ARRAY:
        text += ": write the numbers with a decimal point"
    return text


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
    # Read by people (`ros2 param describe`) and by the parameter tests: "6 values; each
    # > 0.0 and <= 1000000000.0", ">= 0.0 and <= 5.0", "one of ['pd', 'smc']".
    parts = []
    if spec.length is not None:
        parts.append(f"{spec.length} values" + (" or none" if spec.allow_empty else ""))
    if spec.choices is not None:
        parts.append(f"one of {list(spec.choices)}")
    elif spec.lo is not None or spec.hi is not None:
        lo = "" if spec.lo is None else (f"> {spec.lo}" if spec.open_lo else f">= {spec.lo}")
        hi = "" if spec.hi is None else f"<= {spec.hi}"
        each = "each " if isinstance(spec.default, list) else ""
        parts.append(each + " and ".join(x for x in (lo, hi) if x))
    desc.additional_constraints = "; ".join(parts)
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
                # "Trying to set parameter 'x' to '1' of type 'INTEGER', expecting type ..."
                found = re.search(r"to '(.*)' of type '(\w+)'", str(exc))
                got = (f"{TYPE_NAMES[Parameter.Type[found.group(2)]]} ({found.group(1)})"
                       if found and found.group(2) in Parameter.Type.__members__ else str(exc))
                expected = Parameter.Type.from_parameter_value(s.default)
                hint = (f": write {found.group(1)}.0" if found and found.group(2) == "INTEGER"
                        and expected == Parameter.Type.DOUBLE else "")
                raise ValueError(f"{s.name} is {TYPE_NAMES[expected]}; got {got} at start-up"
                                 f"{hint}") from None
            except InvalidParameterValueException as exc:   # outside the descriptor's range
                reason = str(exc).partition("Reason: ")[2].removesuffix(f": {s.name}")
                raise ValueError(f"{reason or exc} (start-up value)") from None
            value = param.value
            reason = check(s, value)
            if reason:
                raise ValueError(reason)
            self.values[s.name] = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value
        # name -> reason, for the parameters of the set in progress whose type was wrong
        self._type_refusals: dict[str, str] = {}
        node.add_pre_set_parameters_callback(self._check_types)
        node.add_on_set_parameters_callback(self._validate)

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def _check_types(self, params: list[Parameter]) -> list[Parameter]:
        """Pre-set callback: a value of the wrong type for a declared parameter is noted
        with its reason and replaced by the current value, which passes rclpy's descriptor
        checks, so that ``_validate`` runs and refuses it with that reason (rclpy's own
        refusal would not name the parameter). An empty array of another array type is
        the empty array of the declared type (it has no element type)."""
        self._type_refusals = {}
        out = []
        for p in params:
            if not self._node.has_parameter(p.name):
                out.append(p)     # rclpy refuses undeclared names, naming them
                continue
            descriptor = self._node.describe_parameter(p.name)
            expected = Parameter.Type(descriptor.type)
            if descriptor.dynamic_typing or p.type_ == expected:
                out.append(p)
            elif expected in ARRAY_TYPES and p.type_ in ARRAY_TYPES and len(p.value) == 0:
                out.append(Parameter(p.name, expected, []))
            else:
                self._type_refusals[p.name] = type_reason(p.name, expected, p)
                out.append(self._node.get_parameter(p.name))
        return out

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in self._type_refusals:
                return SetParametersResult(successful=False, reason=self._type_refusals.pop(p.name))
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
