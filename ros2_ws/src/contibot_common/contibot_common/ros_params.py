"""Declaring validated ROS parameters once: type, default, description, range, runtime.

Used by every contibot node. A value outside its range, of the wrong length, not
finite or of the wrong type is refused with ``SetParametersResult(successful=False,
reason=...)``, the reason naming the parameter, and the old value stays; nothing is
clamped or converted silently.

Who refuses what (rclpy checks the descriptor before any on-set callback runs):

- read-only (``runtime=False``): rclpy, "Trying to set a read-only parameter: NAME.";
- a scalar outside a closed range (``lo``..``hi``, NaN and Inf included): rclpy, from
  the descriptor's range, "Parameter NAME out of range ..." (such a spec is not checked
  again here: rclpy refused everything ``check`` would find before any callback runs;
  rclpy's range test accepts a double within a relative 1e-6 of a bound, e.g. 5.000004
  for ``hi`` 5.0, which is the ROS 2 range semantics and is kept);
- the wrong type: rclpy would say "Wrong parameter type, expected 'Type.DOUBLE' got
  'Type.STRING'" without naming the parameter, so a pre-set callback catches it first
  (for every declared parameter of the node, rclpy's own ``use_sim_time`` included) and
  the on-set callback refuses it with a reason that names it;
- everything else (open ranges, arrays, lengths, choices): ``check``; combinations and
  what only the node can judge: the node's ``validate``.

Validation and side effects stay apart, as in ros2/demos ``set_parameters_callback.py``:
the on-set callback only validates (``check``, then ``validate(changes)``, which returns
a reason or '' and changes nothing); once rclpy has stored the values, a post-set
callback updates ``values`` and calls ``apply(changes)``, which acts. A refused set
therefore never acts, and an accepted one acts once.
"""
from __future__ import annotations

import re
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from contibot_common.params import Spec, check, constraints, is_number  # noqa: F401 (Spec re-exported)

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


def ranged_by_rclpy(spec: Spec) -> bool:
    """A number with a closed range: the descriptor's range makes rclpy refuse, before any
    callback, every value ``check`` would refuse (NaN and Inf included)."""
    return is_number(spec.default) and spec.lo is not None and spec.hi is not None and not spec.open_lo


def _descriptor(spec: Spec) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=spec.description, read_only=not spec.runtime,
                               dynamic_typing=False)
    if ranged_by_rclpy(spec):
        if isinstance(spec.default, int):
            desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                            to_value=float(spec.hi), step=0.0)]
    # Read by people (`ros2 param describe`) and by the parameter tests.
    desc.additional_constraints = constraints(spec)
    return desc


def _plain(value: Any) -> Any:
    """A parameter value as Python lists (rclpy gives arrays as array.array or tuples)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return list(value) if isinstance(value, tuple) else value


class ParameterSet:
    """Declares the specs on a node, checks every change, keeps current values, and acts
    on accepted changes.

    ``validate(changes)`` (name -> new value, only the parameters of this set) runs in
    the on-set callback after ``check`` and returns why the set is refused, or ''; it may
    read the node (``values`` still holds the old values) but must change nothing.
    ``apply(changes)`` runs in the post-set callback, once rclpy has stored the accepted
    values and ``values`` holds them; it does what the change means for the node.
    """

    def __init__(self, node: Node, specs: Sequence[Spec],
                 validate: Callable[[dict[str, Any]], str] | None = None,
                 apply: Callable[[dict[str, Any]], None] | None = None) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._validate_changes = validate
        self._apply = apply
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
            value = _plain(param.value)
            reason = "" if ranged_by_rclpy(s) else check(s, value)
            if reason:
                raise ValueError(reason)
            self.values[s.name] = value
        # name -> reason, for the parameters of the set in progress whose type was wrong
        self._type_refusals: dict[str, str] = {}
        node.add_pre_set_parameters_callback(self._check_types)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._after_set)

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

    def _changes(self, params: list[Parameter]) -> dict[str, Any]:
        return {p.name: _plain(p.value) for p in params if p.name in self._specs}

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        """On-set callback: validation only, nothing changes here."""
        for p in params:
            if p.name in self._type_refusals:
                return SetParametersResult(successful=False, reason=self._type_refusals.pop(p.name))
        changes = self._changes(params)
        for name, value in changes.items():
            spec = self._specs[name]
            reason = "" if ranged_by_rclpy(spec) else check(spec, value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        if changes and self._validate_changes is not None:
            reason = self._validate_changes(changes)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _after_set(self, params: list[Parameter]) -> None:
        """Post-set callback: rclpy stored the values; keep them and act."""
        changes = self._changes(params)
        if not changes:
            return
        self.values.update(changes)
        if self._apply is not None:
            self._apply(changes)
