"""ROS messages as JSON for Foxglove's ``json`` encoding, with a JSON schema per type.

Works on any rosidl-generated Python message by its introspection (``SLOT_TYPES`` and
``get_fields_and_field_types``), without importing rclpy. Times and durations become
``{"sec", "nsec"}`` (what Foxglove reads as a time); NaN and infinities, which JSON cannot
hold, become ``null``.
"""
from __future__ import annotations

import importlib
import json
import math
from typing import Any

NUMBER_TYPES = ("float", "double", "long double")
INTEGER_TYPES = ("char", "octet", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                 "int64", "uint64", "wchar")
TIME_TYPES = (("builtin_interfaces", "Time"), ("builtin_interfaces", "Duration"))
TIME_SCHEMA = {"type": "object", "properties": {"sec": {"type": "integer"},
                                                "nsec": {"type": "integer"}}}


def type_name(msg_class: type) -> str:
    """``sensor_msgs.msg.JointState`` -> ``sensor_msgs/msg/JointState``."""
    package = msg_class.__module__.split(".")[0]
    return f"{package}/msg/{msg_class.__name__}"


def _message_class(namespaced) -> type:
    module = importlib.import_module(".".join(namespaced.namespaces))
    return getattr(module, namespaced.name)


def _slot_schema(slot) -> dict:
    kind = type(slot).__name__
    if kind == "BasicType":
        if slot.typename in NUMBER_TYPES:
            return {"type": ["number", "null"]}
        if slot.typename == "boolean":
            return {"type": "boolean"}
        if slot.typename in INTEGER_TYPES:
            return {"type": "integer"}
        raise ValueError(f"no JSON schema for the basic type {slot.typename!r}")
    if kind in ("UnboundedString", "BoundedString", "UnboundedWString", "BoundedWString"):
        return {"type": "string"}
    if kind in ("Array", "UnboundedSequence", "BoundedSequence"):
        return {"type": "array", "items": _slot_schema(slot.value_type)}
    if kind == "NamespacedType":
        if (slot.namespaces[0], slot.name) in TIME_TYPES:
            return TIME_SCHEMA
        return json_schema(_message_class(slot))
    raise ValueError(f"no JSON schema for the field type {kind}")


def json_schema(msg_class: type) -> dict:
    """The JSON schema of a message type (an object with one property per field)."""
    names = list(msg_class.get_fields_and_field_types())
    return {"type": "object", "title": type_name(msg_class),
            "properties": {n: _slot_schema(s) for n, s in zip(names, msg_class.SLOT_TYPES)}}


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    return value


def to_dict(msg: Any) -> Any:
    """A message (or field value) -> plain JSON-able data (NaN still as float)."""
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is not None:
        cls = type(msg)
        if (cls.__module__.split(".")[0], cls.__name__) in TIME_TYPES:
            return {"sec": msg.sec, "nsec": msg.nanosec}
        return {name: to_dict(getattr(msg, name)) for name in fields()}
    if isinstance(msg, (list, tuple)):
        return [to_dict(v) for v in msg]
    if hasattr(msg, "tolist"):       # numpy arrays (fixed arrays), array.array (sequences)
        return msg.tolist()
    if isinstance(msg, bytes):       # a ``byte`` field (one byte), or byte[] items
        return msg[0] if len(msg) == 1 else list(msg)
    return msg


def dumps(data: Any) -> bytes:
    """Strict JSON bytes; non-finite numbers become null."""
    try:
        text = json.dumps(data, allow_nan=False, separators=(",", ":"))
    except ValueError:
        text = json.dumps(_finite(data), allow_nan=False, separators=(",", ":"))
    return text.encode()


def to_json(msg: Any) -> bytes:
    """A ROS message -> strict JSON bytes for a ``json`` channel."""
    return dumps(to_dict(msg))
