"""MCAP bags laid out as rosbag2 writes them, without rclpy (pure I/O).

Profile ``ros2``; one ``ros2msg`` schema per type holding the type's .msg text followed by
every message it depends on, each after a line of 80 '=' and ``MSG: pkg/Type`` (the way
rosbag2 concatenates them); ``cdr`` messages; channel metadata ``offered_qos_profiles``
and ``topic_type_hash``; the ``rosbag2`` metadata record; ``metadata.yaml`` beside the file.
"""
from __future__ import annotations

import functools
import json
import os
import re
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import yaml
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.summary import Summary
from mcap.writer import CompressionType, Writer

SEPARATOR = "=" * 80


class BagError(Exception):
    """A bag that cannot be read: missing, empty, damaged, inconsistent, or foreign.

    The message is one line (what is wrong, and where)."""


def one_line(exc: BaseException | str) -> str:
    """An error message on one line (YAML and decoder errors span several)."""
    return " ".join(str(exc).split())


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


@dataclass
class TopicStats:
    type_name: str
    qos: str
    type_hash: str | None = None       # None: looked up from the installed type
    received: int = 0
    written: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class _File:
    path: str
    start: int | None = None
    end: int | None = None
    count: int = 0


@dataclass
class BagWriter:
    """Writes the MCAP files of a rosbag2 bag folder, and its metadata.yaml at close.

    Files are ``<folder>_<i>.mcap``; a new one starts when the current one exceeds
    ``max_bag_size`` bytes or spans ``max_bag_duration`` seconds of log time (0: no limit),
    like ``ros2 bag record --max-bag-size / --max-bag-duration``.
    """

    folder: Path
    compression: str = "zstd"
    chunk_size: int = 1024 * 1024
    max_bag_size: int = 0
    max_bag_duration: float = 0.0
    topics: dict[str, TopicStats] = field(default_factory=dict)
    custom_data: dict[str, str] | None = None   # metadata.yaml custom_data (ros2 bag record --custom-data)

    def __post_init__(self) -> None:
        self.folder = Path(self.folder)
        if self.folder.exists() and any(self.folder.iterdir()):
            raise BagError(f"output folder {self.folder} exists and is not empty")
        if self.compression not in ("zstd", "lz4", "none"):
            raise BagError(f"compression must be zstd, lz4 or none, got {self.compression!r}")
        if self.max_bag_size < 0 or self.max_bag_duration < 0:
            raise BagError("max_bag_size and max_bag_duration must be >= 0 (0: no splitting)")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.files: list[_File] = []
        self._topic_types: dict[str, tuple[str, str]] = {}
        self._schema_data: dict[str, bytes] = {}
        self._closed = False
        self._open()

    def _open(self) -> None:
        name = f"{self.folder.name}_{len(self.files)}.mcap"
        self.files.append(_File(name))
        self._stream = open(self.folder / name, "wb")
        # enable_data_crcs: the data-end record carries the CRC of the whole data
        # section, so that a reader detects a damaged byte anywhere in the file.
        self._writer = Writer(self._stream, chunk_size=self.chunk_size, enable_data_crcs=True,
                              compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                                           "none": CompressionType.NONE}[self.compression])
        self._writer.start(profile="ros2", library="contibot-recorder")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        for topic, (type_name, qos) in self._topic_types.items():
            self._register(topic, type_name, qos)

    def _finish_file(self) -> str:
        text = yaml.safe_dump(self.metadata(), sort_keys=False)
        self._writer.add_metadata("rosbag2", {"serialized_metadata": text, "ROS_DISTRO": "jazzy"})
        self._writer.finish()
        self._stream.close()
        return text

    def _register(self, topic: str, type_name: str, qos_yaml: str, hash_text: str | None = None) -> None:
        if type_name not in self._schemas:
            data = self._schema_data.get(type_name)
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg",
                data=data if data is not None else schema_text(type_name).encode())
        stats = self.topics.get(topic)
        hash_ = stats.type_hash if stats is not None else hash_text
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml,
                      "topic_type_hash": type_hash(type_name) if hash_ is None else hash_})

    def add_topic(self, topic: str, type_name: str, qos_yaml: str, schema_data: bytes | None = None,
                  type_hash_text: str | None = None) -> None:
        """A topic of ``type_name``; ``schema_data``/``type_hash_text``: as found in another
        bag (recover), instead of the installed type's definition and hash."""
        if topic in self._channels:
            return
        if schema_data is not None:
            self._schema_data.setdefault(type_name, schema_data)
        self._register(topic, type_name, qos_yaml, type_hash_text)
        self.topics[topic] = TopicStats(type_name, qos_yaml, type_hash_text)
        self._topic_types[topic] = (type_name, qos_yaml)

    def _split_due(self, log_time_ns: int) -> bool:
        current = self.files[-1]
        if current.count == 0:
            return False
        if self.max_bag_duration > 0 and log_time_ns - current.start >= self.max_bag_duration * 1e9:
            return True
        return self.max_bag_size > 0 and self._stream.tell() >= self.max_bag_size

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int) -> None:
        stats = self.topics[topic]
        stats.received += 1
        if self._split_due(log_time_ns):
            self._finish_file()
            self._open()
        self._writer.add_message(self._channels[topic], log_time=log_time_ns, data=data,
                                 publish_time=publish_time_ns, sequence=stats.written)
        stats.written += 1
        stats.first_ns = log_time_ns if stats.first_ns is None else min(stats.first_ns, log_time_ns)
        stats.last_ns = log_time_ns if stats.last_ns is None else max(stats.last_ns, log_time_ns)
        current = self.files[-1]
        current.count += 1
        current.start = log_time_ns if current.start is None else min(current.start, log_time_ns)
        current.end = log_time_ns if current.end is None else max(current.end, log_time_ns)

    def metadata(self) -> dict:
        firsts = [s.first_ns for s in self.topics.values() if s.first_ns is not None]
        lasts = [s.last_ns for s in self.topics.values() if s.last_ns is not None]
        start = min(firsts) if firsts else 0
        duration = (max(lasts) - start) if lasts else 0
        count = sum(s.written for s in self.topics.values())
        return {"rosbag2_bagfile_information": {
            "version": 9, "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t, "type": s.type_name, "serialization_format": "cdr",
                                    "offered_qos_profiles": s.qos,
                                    "type_description_hash": s.type_hash if s.type_hash is not None
                                    else type_hash(s.type_name)},
                 "message_count": s.written} for t, s in self.topics.items()],
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [f.path for f in self.files],
            "files": [{"path": f.path,
                       "starting_time": {"nanoseconds_since_epoch": f.start or 0},
                       "duration": {"nanoseconds": (f.end or 0) - (f.start or 0)},
                       "message_count": f.count} for f in self.files],
            "custom_data": dict(self.custom_data) if self.custom_data else None, "ros_distro": "jazzy"}}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        text = self._finish_file()
        (self.folder / "metadata.yaml").write_text(text)


def parse_custom_data(text: str) -> dict[str, str]:
    """A ``custom_data`` mapping from JSON or YAML text ('' gives {}); numbers and booleans
    become strings, as ``ros2 bag record --custom-data key=value`` stores them. Raises
    BagError naming what is wrong."""
    if not text.strip():
        return {}
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BagError(f"custom_data is not JSON or YAML ({one_line(exc)})") from None
    if not isinstance(value, dict):
        raise BagError(f"custom_data must be a mapping of strings (key: value), got {type(value).__name__}")
    out = {}
    for key, item in value.items():
        if not isinstance(key, str) or not key:
            raise BagError(f"custom_data keys must be non-empty strings, got {key!r}")
        if isinstance(item, bool):
            item = "true" if item else "false"
        if not isinstance(item, (str, int, float)):
            raise BagError(f"custom_data[{key!r}] must be a string or a number, got {type(item).__name__}")
        out[key] = str(item)
    return out


def _file_index(path: Path) -> tuple[int, str]:
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(m.group(1)) if m else 0, path.name)


RECOVER_HINT = "python -m contibot_bag.bag_cli recover keeps its intact chunks"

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
            files = sorted(path.glob("*.mcap"), key=_file_index)
            if not files:
                raise BagError(f"{path}: no .mcap file in this folder")
            missing = _gaps(files)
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


def _gaps(files: list[Path]) -> list[str]:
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


# -- MCAP records, read defensively ------------------------------------------------------
MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4
_DATA_END_SIZE = 1 + 8 + 4
_OPCODES = {int(op) for op in Opcode}
_BLOCK = 1 << 20
_MAX_CHUNK = 1 << 32          # uncompressed bytes a chunk may declare


class _Damage(Exception):
    """A complete record (or the layout of a file) that is not valid."""


class _Cut(Exception):
    """The file ends inside a record."""


class _Cursor:
    """Reads one record's fields, never past its end."""

    def __init__(self, data: bytes, what: str) -> None:
        self.data, self.pos, self.what = data, 0, what

    def take(self, n: int) -> bytes:
        end = self.pos + n
        if end > len(self.data):
            raise _Damage(f"{self.what} record: a field runs past the end of the record")
        out = self.data[self.pos:end]
        self.pos = end
        return out

    def u16(self) -> int:
        return struct.unpack("<H", self.take(2))[0]

    def u32(self) -> int:
        return struct.unpack("<I", self.take(4))[0]

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode("utf-8")
        except UnicodeDecodeError:
            raise _Damage(f"{self.what} record: a string that is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > len(self.data):
            raise _Damage(f"{self.what} record: a map runs past the end of the record")
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise _Damage(f"{self.what} record: a map does not end where its length says")
        return out


def _schema(body: bytes) -> Schema:
    c = _Cursor(body, "schema")
    id_, name, encoding = c.u16(), c.string(), c.string()
    return Schema(id=id_, name=name, encoding=encoding, data=c.take(c.u32()))


def _channel(body: bytes) -> Channel:
    c = _Cursor(body, "channel")
    id_, schema_id, topic, encoding = c.u16(), c.u16(), c.string(), c.string()
    return Channel(id=id_, schema_id=schema_id, topic=topic, message_encoding=encoding,
                   metadata=c.string_map())


def _message(body: bytes) -> Message:
    c = _Cursor(body, "message")
    channel_id, sequence, log_time, publish_time = c.u16(), c.u32(), c.u64(), c.u64()
    return Message(channel_id=channel_id, sequence=sequence, log_time=log_time,
                   publish_time=publish_time, data=body[c.pos:])


_PARSE = {Opcode.SCHEMA: _schema, Opcode.CHANNEL: _channel, Opcode.MESSAGE: _message}


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    """At most size + 1 bytes out (a damaged stream cannot blow up memory)."""
    if kind == "":
        return data
    if kind == "zstd":
        import zstandard
        try:
            reader = zstandard.ZstdDecompressor().stream_reader(data)
            parts, total = [], 0
            while total <= size:
                piece = reader.read(min(_BLOCK, size + 1 - total))
                if not piece:
                    break
                parts.append(piece)
                total += len(piece)
            return b"".join(parts)
        except zstandard.ZstdError as exc:
            raise _Damage(f"chunk: zstd data do not decompress ({one_line(exc)})") from None
    if kind == "lz4":
        import lz4.frame
        try:
            return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:
            raise _Damage(f"chunk: lz4 data do not decompress ({one_line(exc)})") from None
    raise _Damage(f"chunk: unknown compression {kind!r}")


def _chunk_records(body: bytes) -> list:
    """Schemas, channels and messages of a chunk; _Damage unless all of it is intact."""
    c = _Cursor(body, "chunk")
    c.u64(), c.u64()                              # message start and end time
    size, crc = c.u64(), c.u32()
    kind = c.string()
    data = c.take(c.u64())
    if size > _MAX_CHUNK:
        raise _Damage(f"chunk: declares {size} uncompressed bytes")
    raw = _decompress(kind, data, size)
    if len(raw) != size:
        raise _Damage(f"chunk: holds {len(raw)}{'+' if len(raw) > size else ''} bytes, declares {size}")
    if crc and zlib.crc32(raw) != crc:
        raise _Damage("chunk: CRC of its records does not match")
    records, pos = [], 0
    while pos < len(raw):
        if pos + 9 > len(raw):
            raise _Damage("chunk: a record header runs past the chunk")
        op, length = raw[pos], int.from_bytes(raw[pos + 1:pos + 9], "little")
        end = pos + 9 + length
        if end > len(raw):
            raise _Damage("chunk: a record runs past the chunk")
        if op in _PARSE:
            records.append(_PARSE[op](raw[pos + 9:end]))
        elif op < 0x80:                           # 0x80-0xff: private records, skipped
            raise _Damage(f"chunk: record opcode {op:#x} does not belong in a chunk")
        pos = end
    return records


def _chunk_header_plausible(head: bytes, length: int) -> bool:
    """A cheap look at a candidate chunk record (its first 32 body bytes) when resyncing."""
    if len(head) < 32 or length < 40:
        return False
    size, kind_len = int.from_bytes(head[16:24], "little"), int.from_bytes(head[28:32], "little")
    if size > _MAX_CHUNK or kind_len not in (0, 3, 4):
        return False
    return True


class _Reader:
    """Random access to one file by pread (no mmap: a file cut under us is an error, not SIGBUS)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_RDONLY)
        self.size = os.fstat(self.fd).st_size

    def close(self) -> None:
        os.close(self.fd)

    def read(self, pos: int, n: int) -> bytes:
        data = os.pread(self.fd, n, pos) if n > 0 else b""
        if len(data) != n:
            raise _Cut(f"the file ends at byte {pos + len(data)}")
        return data

    def record(self, pos: int, limit: int) -> tuple[int, int, int]:
        """(opcode, body start, end) of the record at pos; _Cut if it runs past limit."""
        if pos + 9 > limit:
            raise _Cut(f"a record header at byte {pos} runs past byte {limit}")
        head = self.read(pos, 9)
        end = pos + 9 + int.from_bytes(head[1:], "little")
        if end > limit:
            raise _Cut(f"the record at byte {pos} runs past byte {limit}")
        return head[0], pos + 9, end

    def crc(self, start: int, end: int, value: int = 0) -> int:
        pos = start
        while pos < end:
            n = min(_BLOCK, end - pos)
            value = zlib.crc32(self.read(pos, n), value)
            pos += n
        return value


@dataclass
class _End:
    """What the footer and summary of a complete file say."""

    data_limit: int                     # where the data section ends
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    chunk_offsets: list[int]
    message_count: int | None


def _read_end(f: _Reader) -> _End:
    """Footer and summary. _Cut: the file has no end (unfinished); _Damage: a damaged end."""
    if f.size < 8 + _DATA_END_SIZE + _FOOTER_SIZE + 8 or f.read(f.size - 8, 8) != MAGIC:
        raise _Cut("no closing MCAP magic")
    fpos = f.size - 8 - _FOOTER_SIZE
    foot = f.read(fpos, _FOOTER_SIZE)
    if foot[0] != Opcode.FOOTER or int.from_bytes(foot[1:9], "little") != 20:
        raise _Damage("no valid footer before the closing magic")
    summary_start, offsets_start, crc = struct.unpack("<QQI", foot[9:])
    if summary_start and not 8 + _DATA_END_SIZE <= summary_start <= fpos:
        raise _Damage(f"footer: summary start {summary_start} lies outside the file")
    if offsets_start and not (summary_start and summary_start <= offsets_start <= fpos):
        raise _Damage(f"footer: summary offset start {offsets_start} lies outside the summary")
    if crc and zlib.crc32(foot[:_FOOTER_SIZE - 4], f.crc(summary_start, fpos) if summary_start else 0) != crc:
        raise _Damage("summary CRC does not match")
    end = _End(summary_start or fpos, {}, {}, [], None)
    pos = summary_start
    while summary_start and pos < fpos:
        try:
            op, b, e = f.record(pos, fpos)
        except _Cut:
            raise _Damage(f"summary: the record at byte {pos} runs into the footer") from None
        if op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK_INDEX, Opcode.STATISTICS):
            body = f.read(b, e - b)
            if op == Opcode.SCHEMA:
                schema = _schema(body)
                end.schemas[schema.id] = schema
            elif op == Opcode.CHANNEL:
                channel = _channel(body)
                end.channels[channel.id] = channel
            elif op == Opcode.CHUNK_INDEX:
                c = _Cursor(body, "chunk index")
                c.u64(), c.u64()
                offset = c.u64()
                if not 8 <= offset < end.data_limit:
                    raise _Damage(f"summary: a chunk index points at byte {offset}, outside the data")
                end.chunk_offsets.append(offset)
            else:
                end.message_count = _Cursor(body, "statistics").u64()
        elif op not in (Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET) and op < 0x80:
            raise _Damage(f"summary: record opcode {op:#x} does not belong in a summary")
        pos = e
    return end


def _walk(f: _Reader, limit: int, unfinished: bool) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message of the data section [8, limit). Complete files: any flaw is _Damage.
    Unfinished files (a killed writer): stops quietly at a record the file ends inside."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    pos = 8
    while pos < limit:
        try:
            op, b, e = f.record(pos, limit)
        except _Cut as exc:
            if unfinished:
                return
            raise _Damage(f"{exc} (the end of the data section)") from None
        if pos == 8 and op != Opcode.HEADER:
            raise _Damage("the first record is not an MCAP header")
        if op in (Opcode.DATA_END, Opcode.FOOTER):
            if not unfinished:
                raise _Damage(f"a {Opcode(op).name.lower()} record at byte {pos}, before the end of the data")
            if op == Opcode.DATA_END:
                crc = _Cursor(f.read(b, e - b), "data end").u32()
                if crc and f.crc(0, pos) != crc:
                    raise _Damage("data section CRC does not match")
            return
        if op in _PARSE or op == Opcode.CHUNK:
            try:
                body = f.read(b, e - b)
            except _Cut as exc:                   # the file shrank while read
                raise _Damage(str(exc)) from None
            try:
                records = _chunk_records(body) if op == Opcode.CHUNK else [_PARSE[op](body)]
            except _Damage as exc:
                raise _Damage(f"{exc} (record at byte {pos})") from None
        elif op not in _OPCODES and op < 0x80:
            raise _Damage(f"unknown record opcode {op:#x} at byte {pos}")
        else:
            records = []
        for rec in records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                if rec.schema_id and rec.schema_id not in schemas:
                    raise _Damage(f"channel {rec.topic} refers to schema {rec.schema_id}, defined nowhere before it")
                channels[rec.id] = rec
            else:
                channel = channels.get(rec.channel_id)
                if channel is None:
                    raise _Damage(f"a message on channel {rec.channel_id}, defined nowhere before it")
                yield schemas.get(channel.schema_id), channel, rec
        pos = e


def _check_file(f: _Reader, complete: bool) -> _End | None:
    """Structure and CRCs of one file, before any of it is read: its end (None: it has
    none, a killed writer's file, allowed unless complete), the data-end record where the
    footer says, the data section's CRC. _Damage otherwise."""
    if f.read(0, min(8, f.size)) != MAGIC:
        raise _Damage("not an MCAP file (no MCAP magic at its start)")
    try:
        end = _read_end(f)
    except _Cut:
        if complete:
            raise _Damage("the file is cut short (no footer and closing magic)") from None
        return None
    data_end = end.data_limit - _DATA_END_SIZE
    tail = f.read(data_end, _DATA_END_SIZE)
    if tail[0] != Opcode.DATA_END or int.from_bytes(tail[1:9], "little") != 4:
        raise _Damage("no data-end record where the footer says the data section ends")
    crc = int.from_bytes(tail[9:], "little")
    if crc and f.crc(0, data_end) != crc:
        raise _Damage("data section CRC does not match")
    return end


# mcap raises what it meets on bytes it cannot parse (its own errors, struct, zstd, lz4,
# a channel or schema id missing from the summary): all of it means a damaged file here.
_MCAP_ERRORS = (McapError, struct.error, KeyError, IndexError, ValueError, RuntimeError, EOFError, OSError)


def _library_messages(path: Path, topics: set[str] | None, starting_at: int | None):
    """The messages of a complete, checked file, read by mcap's SeekingReader through the
    file's summary (chunk indexes; chunks without a wanted topic are skipped), chunk CRCs
    validated, in file order. _Damage for anything mcap cannot read (the file changed since
    it was checked, or a foreign writer's file without CRCs)."""
    with open(path, "rb") as stream:
        try:
            reader = make_reader(stream, validate_crcs=True)
            messages = iter(reader.iter_messages(topics=sorted(topics) if topics is not None else None,
                                                 log_time_order=False, starting_at=starting_at))
        except _MCAP_ERRORS as exc:
            raise _Damage(f"mcap cannot read it ({one_line(exc)})") from None
        while True:
            try:
                item = next(messages)
            except StopIteration:
                return
            except Exception as exc:  # noqa: BLE001 - zstd's and lz4's errors too: see _MCAP_ERRORS
                raise _Damage(f"mcap cannot read it ({type(exc).__name__}: {one_line(exc)})") from None
            yield item


def _file_records(f: _Reader, end: _End | None, topics: set[str] | None = None,
                  starting_at: int | None = None) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Messages of one checked file, optionally of some topics only and from a log time on.

    A complete file is read by mcap (_library_messages). A file with no end (a killed
    writer's) has no summary to be read by, and mcap's linear reader raises at the cut
    without saying where the last complete record ended: that file is walked by hand,
    up to its last complete record."""
    if end is None:
        for item in _walk(f, f.size, unfinished=True):
            if (topics is None or item[1].topic in topics) and (starting_at is None or item[2].log_time >= starting_at):
                yield item
        return
    count = 0
    for item in _library_messages(f.path, topics, starting_at):
        count += 1
        yield item
    if topics is None and starting_at is None and end.message_count is not None and count != end.message_count:
        raise _Damage(f"holds {count} messages, its statistics say {end.message_count}")


def _open_checked(file: Path, complete: bool) -> tuple[_Reader, _End | None]:
    """The file, its structure and CRCs checked (hand-written: mcap's SeekingReader checks
    neither the summary CRC nor the data section's, and its linear reader checks the latter
    only after it has yielded every message)."""
    try:
        f = _Reader(file)
    except OSError as exc:
        raise BagError(f"{file}: cannot be read ({exc.strerror})") from None
    try:
        return f, _check_file(f, complete)
    except (_Damage, _Cut) as exc:
        f.close()
        raise BagError(f"{file}: damaged: {exc}; {RECOVER_HINT}") from None


def iter_records(path: Path | str, topics: set[str] | None = None,
                 starting_at: int | None = None) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message of a bag in file order (of ``topics`` only, logged at ``starting_at``
    ns or later, when given). Raises BagError for a bag that is not intact.

    A bag with metadata.yaml was closed by its writer: each file must be complete, every
    CRC must match, and the counts and times must agree with metadata.yaml. Without
    metadata.yaml (a killed recorder) a file that has no end yields everything up to its
    last complete record; damage before that is an error all the same. Every file's
    structure and CRCs, and its statistics against metadata.yaml, are checked before the
    first message is yielded; after the last, the messages read (all of them, when no
    selection was given) are checked against metadata.yaml and the statistics.
    """
    layout = bag_layout(path)
    complete = layout.info is not None
    if complete:
        _summarize(layout)          # every file checked, its statistics against metadata.yaml
    else:
        for file in layout.files:
            _open_checked(file, complete)[0].close()
    per_file: list[tuple[int, int | None, int | None]] = []
    per_topic: Counter[str] = Counter()
    for file in layout.files:
        count, first, last = 0, None, None
        f, end = _open_checked(file, complete)
        try:
            for schema, channel, message in _file_records(f, end, topics, starting_at):
                count += 1
                per_topic[channel.topic] += 1
                t = message.log_time
                first = t if first is None or t < first else first
                last = t if last is None or t > last else last
                yield schema, channel, message
        except (_Damage, _Cut) as exc:
            raise BagError(f"{file}: damaged: {exc}; {RECOVER_HINT}") from None
        finally:
            f.close()
        per_file.append((count, first, last))
    if complete and topics is None and starting_at is None:
        _check_against_metadata(layout, per_file, per_topic)


@dataclass
class TopicInfo:
    """One topic of a bag, as its channel and schema say (the first file's, for a split bag)."""

    type_name: str | None          # the schema's name; None: the channel has no schema
    message_encoding: str
    qos: str                       # offered_qos_profiles (YAML) as recorded
    type_hash: str                 # topic_type_hash as recorded ("" when none)
    message_count: int = 0


@dataclass
class BagSummary:
    """What a bag holds, without its messages: topics, counts and the log time range [ns]."""

    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int | None           # None: no message
    end_ns: int | None


def _note(topics: dict[str, TopicInfo], schema: Schema | None, channel: Channel, n: int) -> None:
    info = topics.get(channel.topic)
    if info is None:
        info = topics[channel.topic] = TopicInfo(
            schema.name if schema is not None else None, channel.message_encoding,
            channel.metadata.get("offered_qos_profiles", ""), channel.metadata.get("topic_type_hash", ""))
    info.message_count += n


def _summary_of(path: Path) -> Summary | None:
    """mcap's summary of a complete, checked file; None when it has no statistics."""
    with open(path, "rb") as stream:
        try:
            summary = make_reader(stream).get_summary()
        except _MCAP_ERRORS as exc:
            raise _Damage(f"mcap cannot read its summary ({one_line(exc)})") from None
    return summary if summary is not None and summary.statistics is not None else None


def summarize(path: Path | str) -> BagSummary:
    """Topics, counts and time range of a bag, checked as iter_records checks it, without
    reading its messages. Raises BagError for a bag that is not intact.

    Each complete file answers from its summary (mcap's ``get_summary()``: channels,
    schemas, statistics); its structure and CRCs are checked first, and, with
    metadata.yaml, the statistics must agree with it. A file without statistics, or
    without an end (a killed recorder's), has its records walked instead.
    """
    return _summarize(bag_layout(path))


def _summarize(layout: BagLayout) -> BagSummary:
    complete = layout.info is not None
    per_file: list[tuple[int, int | None, int | None]] = []
    per_topic: Counter[str] = Counter()
    topics: dict[str, TopicInfo] = {}
    for file in layout.files:
        f, end = _open_checked(file, complete)
        try:
            summary = _summary_of(file) if end is not None else None
            if summary is not None:
                stats = summary.statistics
                for channel_id, n in sorted(stats.channel_message_counts.items()):
                    channel = summary.channels.get(channel_id)
                    if channel is None:
                        raise _Damage(f"statistics count messages on channel {channel_id}, defined nowhere")
                    _note(topics, summary.schemas.get(channel.schema_id), channel, n)
                    per_topic[channel.topic] += n
                n = stats.message_count
                per_file.append((n, stats.message_start_time if n else None, stats.message_end_time if n else None))
                continue
            count, first, last = 0, None, None
            for schema, channel, message in _file_records(f, end):
                _note(topics, schema, channel, 1)
                per_topic[channel.topic] += 1
                count, t = count + 1, message.log_time
                first = t if first is None or t < first else first
                last = t if last is None or t > last else last
            per_file.append((count, first, last))
        except (_Damage, _Cut) as exc:
            raise BagError(f"{file}: damaged: {exc}; {RECOVER_HINT}") from None
        finally:
            f.close()
    if complete:
        _check_against_metadata(layout, per_file, per_topic)
    firsts = [a for _, a, _ in per_file if a is not None]
    lasts = [b for _, _, b in per_file if b is not None]
    return BagSummary({t: i for t, i in topics.items() if i.message_count}, sum(n for n, _, _ in per_file),
                      min(firsts) if firsts else None, max(lasts) if lasts else None)


def _metadata_mismatch(layout: BagLayout, what: str) -> None:
    raise BagError(f"{layout.path / 'metadata.yaml'}: {what}; the metadata or the files are damaged "
                   f"({RECOVER_HINT} and writes a new metadata.yaml)")


def _check_against_metadata(layout: BagLayout, per_file, per_topic: Counter) -> None:
    info = layout.info

    def fail(what: str) -> None:
        _metadata_mismatch(layout, what)

    total = sum(n for n, _, _ in per_file)
    if info["message_count"] != total:
        fail(f"message_count {info['message_count']}, the files hold {total}")
    listed = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    for topic, n in sorted(per_topic.items()):
        if listed.get(topic) != n:
            fail(f"topic {topic}: {listed.get(topic, 'not listed')} messages, the files hold {n}")
    for topic, n in listed.items():
        if n != per_topic.get(topic, 0):
            fail(f"topic {topic}: {n} messages, the files hold {per_topic.get(topic, 0)}")
    firsts = [a for _, a, _ in per_file if a is not None]
    lasts = [b for _, _, b in per_file if b is not None]
    start = min(firsts) if firsts else 0
    if info["starting_time"]["nanoseconds_since_epoch"] != start:
        fail(f"starting_time {info['starting_time']['nanoseconds_since_epoch']}, the first message is at {start}")
    duration = (max(lasts) - start) if lasts else 0
    if info["duration"]["nanoseconds"] != duration:
        fail(f"duration {info['duration']['nanoseconds']} ns, the messages span {duration} ns")
    for entry, (n, first, last) in zip(info.get("files", []), per_file):
        if entry["message_count"] != n:
            fail(f"file {entry['path']}: {entry['message_count']} messages, it holds {n}")
        if (entry["starting_time"]["nanoseconds_since_epoch"], entry["duration"]["nanoseconds"]) != \
                (first or 0, (last or 0) - (first or 0)):
            fail(f"file {entry['path']}: starting_time/duration differ from its messages")


def read_messages(path: Path | str, topics: set[str] | None = None):
    """Decoded (topic, log_time_ns, message) for the given topics, via mcap_ros2."""
    from mcap_ros2.decoder import DecoderFactory
    factory = DecoderFactory()
    decoders: dict[str, object] = {}   # by topic: channel ids are per file
    for schema, channel, message in iter_records(path, topics):
        decoder = decoders.get(channel.topic)
        # mcap_ros2 raises what it meets on bytes it cannot decode (struct, index, unicode,
        # its own errors): all of it means the same here.
        try:
            if decoder is None:
                if schema is None:
                    raise BagError("no schema")
                decoder = decoders[channel.topic] = factory.decoder_for(channel.message_encoding, schema)
                if decoder is None:
                    raise BagError(f"no decoder for {channel.message_encoding!r}")
            decoded = decoder(message.data)
        except Exception as exc:  # noqa: BLE001 - third-party decoder on bag bytes
            raise BagError(f"{path}: {channel.topic}: the message at log time {message.log_time} "
                           f"does not decode ({one_line(exc)})") from None
        yield channel.topic, message.log_time, decoded


# -- recover ------------------------------------------------------------------------------
def _salvage_file_list(src: Path, notes: list[str]) -> list[Path]:
    if not src.exists():
        raise BagError(f"{src}: no such bag")
    if not src.is_dir():
        return [src]
    names = {p.name for p in src.glob("*.mcap") if p.is_file()}
    meta = src / "metadata.yaml"
    listed: list[str] = []
    if meta.exists():
        try:
            listed = read_metadata(meta)["relative_file_paths"]
        except (BagError, OSError) as exc:
            notes.append(f"metadata.yaml unusable ({one_line(exc).replace(str(meta) + ': ', '')}), "
                         "files taken by name")
    for name in listed:
        if (src / name).is_file():
            names.add(name)
        else:
            notes.append(f"{name} (in metadata.yaml) is missing")
    files = sorted((src / n for n in names), key=_file_index)
    if not files:
        raise BagError(f"{src}: no .mcap file in this folder")
    if not listed:
        notes.extend(f"{name} is missing" for name in _gaps(files))
    return files


def _next_chunk(f: _Reader, start: int, limit: int, offsets: list[int]) -> int | None:
    """Where the next chunk that reads intact starts, from start on (None: none)."""
    if offsets:                                   # the summary's chunk index is exact
        return next((o for o in offsets if o >= start), None)
    pos = start
    while pos < limit:
        block = f.read(pos, min(_BLOCK + 41, limit - pos))
        i = block.find(b"\x06")
        while 0 <= i < _BLOCK:
            q = pos + i
            if i + 41 <= len(block):
                length = int.from_bytes(block[i + 1:i + 9], "little")
                if q + 9 + length <= limit and _chunk_header_plausible(block[i + 9:i + 41], length):
                    try:
                        _chunk_records(f.read(q + 9, length))
                        return q
                    except _Damage:
                        pass
            i = block.find(b"\x06", i + 1)
        pos += _BLOCK
    return None


def _salvage_file(path: Path, notes: list[str]) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message of every intact chunk of one file, whatever else is damaged or missing."""
    try:
        f = _Reader(path)
    except OSError as exc:
        notes.append(f"{path.name} unreadable ({exc.strerror})")
        return
    try:
        if f.size == 0:
            notes.append(f"{path.name} is empty")
            return
        try:
            end = _read_end(f)
        except (_Cut, _Damage):
            end = None
        schemas = dict(end.schemas) if end else {}
        channels = dict(end.channels) if end else {}
        offsets = sorted(end.chunk_offsets) if end else []
        limit = end.data_limit if end else f.size
        visited: set[int] = set()
        skipped, lost = 0, 0
        pos = 8

        def resolve(records):
            nonlocal lost
            for rec in records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif rec.channel_id in channels:
                    channel = channels[rec.channel_id]
                    yield schemas.get(channel.schema_id), channel, rec
                else:
                    lost += 1

        while pos < limit:
            try:
                op, b, e = f.record(pos, limit)
                if op in (Opcode.DATA_END, Opcode.FOOTER):
                    break
                if op not in _OPCODES and op < 0x80:
                    raise _Damage("unknown opcode")
                records = []
                if op == Opcode.CHUNK:
                    records = _chunk_records(f.read(b, e - b))
                    visited.add(pos)
                elif op in _PARSE:
                    records = [_PARSE[op](f.read(b, e - b))]
            except (_Cut, _Damage):
                skipped += 1
                nxt = _next_chunk(f, pos + 1, limit, offsets)
                if nxt is None:
                    break
                pos = nxt
                continue
            yield from resolve(records)
            pos = e
        for offset in offsets:                    # chunks a damaged record made us jump over
            if offset in visited:
                continue
            try:
                op, b, e = f.record(offset, limit)
                if op == Opcode.CHUNK:
                    records = _chunk_records(f.read(b, e - b))
                    yield from resolve(records)
            except (_Cut, _Damage):
                pass
        if skipped:
            notes.append(f"{path.name}: {skipped} damaged or cut region(s) skipped")
        if lost:
            notes.append(f"{path.name}: {lost} message(s) whose channel definition is lost")
    finally:
        f.close()


def recover(src: Path | str, dst: Path | str, notes: list[str] | None = None) -> int:
    """Rewrite what is intact in a bag (killed recorder, damaged or missing files, damaged
    metadata.yaml) into a new, complete bag. Returns the number of messages; what was
    skipped is appended to ``notes``. Raises BagError when nothing is recoverable."""
    src, dst = Path(src), Path(dst)
    notes = [] if notes is None else notes
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise BagError(f"{dst}: exists and is not an empty folder")
    files = _salvage_file_list(src, notes)
    writer = None
    types: dict[str, str] = {}
    count, no_schema, conflicting = 0, 0, 0
    try:
        for file in files:
            for schema, channel, message in _salvage_file(file, notes):
                if schema is None:
                    no_schema += 1
                    continue
                known = types.get(channel.topic)
                if known is None:
                    if writer is None:
                        writer = BagWriter(dst)
                    writer.add_topic(channel.topic, schema.name,
                                     channel.metadata.get("offered_qos_profiles", ""), schema_data=schema.data,
                                     type_hash_text=channel.metadata.get("topic_type_hash", ""))
                    types[channel.topic] = known = schema.name
                if known != schema.name:
                    conflicting += 1
                    continue
                writer.write(channel.topic, message.data, message.log_time, message.publish_time)
                count += 1
    finally:
        if writer is not None:
            writer.close()
    if no_schema:
        notes.append(f"{no_schema} message(s) without a schema")
    if conflicting:
        notes.append(f"{conflicting} message(s) of another type than their topic's first")
    if writer is None:
        raise BagError(f"{src}: no complete message to recover"
                       + (f" ({'; '.join(notes)})" if notes else ""))
    return count
