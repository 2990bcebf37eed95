"""Schemas and type hashes of the installed message types, as rosbag2 writes them into a bag.

The .msg texts and rosidl's type descriptions (``<Type>.json``) are found in the ament
prefixes (AMENT_PREFIX_PATH, as ament_index_python finds them; not imported here, this
module is core and imports no ROS package).
"""
from __future__ import annotations

import functools
import json
import os
from pathlib import Path

from .errors import BagError, one_line

SEPARATOR = "=" * 80


def _share_dirs() -> list[Path]:
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    return [Path(p) / "share" for p in prefixes if p]


def _split_type(type_name: str) -> tuple[str, str, str] | None:
    parts = type_name.split("/")
    return (parts[0], parts[1], parts[2]) if len(parts) == 3 and all(parts) else None


def _installed(pkg: str, name: str, suffix: str) -> Path | None:
    """``share/<pkg>/msg/<name><suffix>`` in the first ament prefix that has it (what
    ament_index_python finds, without importing a ROS package into this core module)."""
    for share in _share_dirs():
        path = share / pkg / "msg" / f"{name}{suffix}"
        if path.exists():
            return path
    return None


def msg_text(type_name: str) -> str:
    """The .msg definition of ``pkg/msg/Type`` from the ament prefixes."""
    parts = _split_type(type_name)
    if parts is None:
        raise BagError(f"{type_name!r} is not a ROS 2 type name (pkg/msg/Type)")
    path = _installed(parts[0], parts[2], ".msg")
    if path is None:
        raise BagError(f"no definition of {type_name} in AMENT_PREFIX_PATH")
    return path.read_text()


@functools.lru_cache(maxsize=256)
def type_description(type_name: str) -> dict | None:
    """The installed type description of ``pkg/msg/Type`` (rosidl's ``<Type>.json``: its
    ``type_description_msg`` with every type it refers to, resolved, and ``type_hashes``);
    None when it is not installed or not readable."""
    parts = _split_type(type_name)
    path = _installed(parts[0], parts[2], ".json") if parts else None
    if path is None:
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def type_hash(type_name: str) -> str:
    """The RIHS01 hash of ``pkg/msg/Type`` from its installed type description ("" when unknown)."""
    for entry in (type_description(type_name) or {}).get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return entry.get("hash_string", "")
    return ""


def _nested_types(description: dict) -> list[str]:
    """The message types a type description's fields refer to, in field order."""
    return [f["type"]["nested_type_name"] for f in description["fields"] if f["type"].get("nested_type_name")]


def schema_text(type_name: str) -> str:
    """rosbag2's concatenated ros2msg definition of a type and all it depends on.

    The .msg texts are the installed ones (rosbag2 stores them as written, comments and
    units included); which types a definition depends on comes from the installed type
    description, where rosidl has resolved every field's type (no parsing of .msg text here).
    Dependencies come in the order their fields are met, each once, as rosbag2 writes them.
    """
    doc = type_description(type_name)
    if doc is None:
        raise BagError(f"no type description of {type_name} (<Type>.json) in AMENT_PREFIX_PATH")
    try:
        msg = doc["type_description_msg"]
        described = {d["type_name"]: d for d in [msg["type_description"], *msg["referenced_type_descriptions"]]}
        parts, seen, todo = [msg_text(type_name)], {type_name}, _nested_types(described[type_name])
        while todo:
            dep = todo.pop(0)
            if dep in seen:
                continue
            seen.add(dep)
            pkg, _, name = dep.split("/")
            parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{msg_text(dep)}")
            todo.extend(_nested_types(described[dep]))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise BagError(f"the type description of {type_name} is not as rosidl writes it ({one_line(exc)})") from None
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"
