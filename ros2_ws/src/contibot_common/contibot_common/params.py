"""Parameter specifications and their checks, ROS-free.

A ``Spec`` states one parameter once: name, default, description, range, length,
choices and whether it can change at runtime. ``check`` gives the reason a value is
refused ('' when allowed). Every node's specs live in a ROS-free module of its package
(``contibot_sim.parameters``, ``contibot_control.parameters`` and ``registry``,
``contibot_bag.parameters``, ``contibot_viz.parameters``): the nodes turn them into ROS
parameters with ``contibot_common.ros_params.ParameterSet``, and
``python -m contibot_bringup.params_doc --write`` writes each node's default config file
and the README's parameter tables from them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence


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


def is_number(value: Any) -> bool:
    """An int or a float, not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def constraints(spec: Spec) -> str:
    """What is allowed, in words: "6 values; each > 0.0 and <= 1000000000.0", ">= 0.0 and
    <= 5.0", "one of ['pd', 'smc']" ('' when anything of the type is)."""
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
    return "; ".join(parts)


def defaults(specs: Sequence[Spec]) -> dict[str, Any]:
    """name -> default, in declaration order."""
    return {s.name: s.default for s in specs}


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
    elif is_number(value):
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


def file_values(params: dict, node: str) -> dict[str, Any]:
    """A node's values in a ROS parameters file (its YAML as a dict): the ``/**``,
    ``/**/<node>`` and ``/<node>`` entries' ``ros__parameters``, merged from the general
    to the specific (the specific wins)."""
    values: dict[str, Any] = {}
    for key in ("/**", f"/**/{node}", f"/{node}"):
        values.update((params.get(key) or {}).get("ros__parameters") or {})
    return values
