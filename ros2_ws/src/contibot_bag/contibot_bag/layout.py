"""A bag's files and its metadata.yaml, checked: which files, in which order, and what they claim."""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .errors import BagError, one_line


def file_index(path: Path) -> tuple[int, str]:
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(m.group(1)) if m else 0, path.name)


# -- metadata.yaml ----------------------------------------------------------------------
# What rosbag2 (metadata version <= 9) writes; keys with "?" are optional. Every value a
# reader relies on is checked for its type, so that a damaged file is refused with the
# key at fault instead of failing later.
_TIME = {"nanoseconds_since_epoch": int}
_DURATION = {"nanoseconds": int}
_TOPIC = {"topic_metadata": {"name": str, "type": str, "serialization_format": str,
                             "?offered_qos_profiles": (str, list), "?type_description_hash": str},
          "message_count": int}
_FILE = {"path": str, "starting_time": _TIME, "duration": _DURATION, "message_count": int}
_STR_MAP = "a mapping of strings"
_INFO = {"version": int, "storage_identifier": str, "duration": _DURATION, "starting_time": _TIME,
         "message_count": int, "topics_with_message_count": [_TOPIC], "relative_file_paths": [str],
         "?compression_format": str, "?compression_mode": str, "?files": [_FILE],
         "?custom_data": _STR_MAP, "?ros_distro": str}
_NAMES = {int: "an integer", str: "a string", list: "a list"}


def _brief(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_type(value: Any, spec: Any, where: str) -> None:
    if isinstance(spec, dict):
        if not isinstance(value, dict):
            raise BagError(f"{where}: expected a mapping, got {_brief(value)}")
        for key, sub in spec.items():
            name = key.lstrip("?")
            if name not in value:
                if key.startswith("?"):
                    continue
                raise BagError(f"{where}: key {name!r} is missing")
            _check_type(value[name], sub, f"{where}.{name}")
    elif isinstance(spec, list):
        if not isinstance(value, list):
            raise BagError(f"{where}: expected a list, got {_brief(value)}")
        for i, item in enumerate(value):
            _check_type(item, spec[0], f"{where}[{i}]")
    elif spec == _STR_MAP:
        if value is not None and not (isinstance(value, dict) and all(
                isinstance(k, str) and isinstance(v, str) for k, v in value.items())):
            raise BagError(f"{where}: expected {_STR_MAP} or nothing, got {_brief(value)}")
    else:
        kinds = spec if isinstance(spec, tuple) else (spec,)
        if isinstance(value, bool) or not isinstance(value, kinds):
            raise BagError(f"{where}: expected {' or '.join(_NAMES[k] for k in kinds)}, got {_brief(value)}")
        if isinstance(value, int) and value < 0:
            raise BagError(f"{where}: expected a count or time >= 0, got {value}")


def read_metadata(path: Path | str) -> dict:
    """The ``rosbag2_bagfile_information`` of a metadata.yaml, checked. Raises BagError."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise BagError(f"{path}: not a text file") from None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise BagError(f"{path}: not valid YAML ({one_line(exc)})") from None
    if not isinstance(doc, dict) or "rosbag2_bagfile_information" not in doc:
        raise BagError(f"{path}: not a rosbag2 metadata file (no rosbag2_bagfile_information mapping)")
    info = doc["rosbag2_bagfile_information"]
    _check_type(info, _INFO, f"{path}: rosbag2_bagfile_information")
    where = f"{path}: rosbag2_bagfile_information"
    if info["storage_identifier"] != "mcap":
        raise BagError(f"{where}.storage_identifier: {info['storage_identifier']!r}, only mcap bags are read here")
    if info.get("compression_format"):
        raise BagError(f"{where}.compression_format: {info['compression_format']!r} (compressed files) "
                       "is not supported; chunk compression is")
    names = info["relative_file_paths"]
    if not names:
        raise BagError(f"{where}.relative_file_paths: empty")
    for name in names:
        if not name or name in (".", "..") or Path(name).name != name:
            raise BagError(f"{where}.relative_file_paths: {name!r} is not a file of the bag folder")
    if len(set(names)) != len(names):
        raise BagError(f"{where}.relative_file_paths: a file is listed twice")
    if "files" in info and [f["path"] for f in info["files"]] != names:
        raise BagError(f"{where}.files: the paths differ from relative_file_paths")
    topics = [t["topic_metadata"]["name"] for t in info["topics_with_message_count"]]
    if len(set(topics)) != len(topics):
        raise BagError(f"{where}.topics_with_message_count: a topic is listed twice")
    return info


@dataclass
class BagLayout:
    """The files of a bag, and its checked metadata.yaml (None: there is none)."""

    path: Path
    files: list[Path]
    info: dict | None


def bag_layout(path: Path | str) -> BagLayout:
    """Files of a bag (a folder, in split order, or one .mcap file). Raises BagError.

    A folder with metadata.yaml (a recorder that closed it) is read as it lists; without
    one (a killed recorder), every ``*.mcap`` in index order, which must not have gaps.
    """
    path = Path(path)
    info = None
    if path.is_dir():
        meta = path / "metadata.yaml"
        if meta.exists():
            info = read_metadata(meta)
            files = [path / name for name in info["relative_file_paths"]]
            for file in files:
                if not file.is_file():
                    raise BagError(f"{file}: listed in metadata.yaml but missing")
        else:
            files = sorted(path.glob("*.mcap"), key=file_index)
            if not files:
                raise BagError(f"{path}: no .mcap file in this folder")
            missing = missing_files(files)
            if missing:
                raise BagError(f"{path}: {', '.join(missing)} missing (the bag's files are numbered from 0)")
    elif not path.exists():
        raise BagError(f"{path}: no such bag")
    else:
        files = [path]
    for file in files:
        if file.stat().st_size == 0:
            raise BagError(f"{file}: empty file")
    return BagLayout(path, files, info)


def missing_files(files: list[Path]) -> list[str]:
    """Names missing from a split series <prefix>_0.mcap, <prefix>_1.mcap, ..."""
    found = [re.fullmatch(r"(.*)_(\d+)\.mcap", f.name) for f in files]
    if not all(found) or len({m.group(1) for m in found}) != 1:
        return []
    have = {int(m.group(2)) for m in found}
    prefix = found[0].group(1)
    return [f"{prefix}_{i}.mcap" for i in range(max(have) + 1) if i not in have]


def bag_files(path: Path | str) -> list[Path]:
    """The .mcap files of a bag (a folder, in split order, or one file). Raises BagError."""
    return bag_layout(path).files


def bag_file(path: Path | str) -> Path:
    """The first .mcap file of a bag given as a folder or a file. Raises BagError."""
    return bag_files(path)[0]
