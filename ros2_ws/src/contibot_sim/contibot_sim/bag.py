"""MCAP bags laid out as rosbag2 writes them, without rclpy (pure I/O).

Profile ``ros2``; one ``ros2msg`` schema per type holding the type's .msg text followed by
every message it depends on, each after a line of 80 '=' and ``MSG: pkg/Type`` (the way
rosbag2 concatenates them); ``cdr`` messages; channel metadata ``offered_qos_profiles``
and ``topic_type_hash``; the ``rosbag2`` metadata record; ``metadata.yaml`` beside the file.
"""
from __future__ import annotations

import json
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import yaml
from mcap.exceptions import McapError
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80


class BagError(Exception):
    """A bag that cannot be read: missing, empty, truncated beyond repair, or foreign."""


def _share_dirs() -> list[Path]:
    prefixes = os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
    return [Path(p) / "share" for p in prefixes if p]


def msg_text(type_name: str) -> str:
    """The .msg definition of ``pkg/msg/Type`` from the ament prefixes."""
    pkg, _, name = type_name.split("/")
    for share in _share_dirs():
        path = share / pkg / "msg" / f"{name}.msg"
        if path.exists():
            return path.read_text()
    raise BagError(f"no definition of {type_name} in AMENT_PREFIX_PATH")


def type_hash(type_name: str) -> str:
    pkg, _, name = type_name.split("/")
    for share in _share_dirs():
        path = share / pkg / "msg" / f"{name}.json"
        if path.exists():
            for entry in json.loads(path.read_text()).get("type_hashes", []):
                if entry["type_name"] == type_name:
                    return entry["hash_string"]
    return ""


def _dependencies(pkg: str, text: str) -> list[str]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        if len(words) < 2 or "=" in words[1]:   # constants are primitives
            continue
        base = re.sub(r"\[.*\]$", "", words[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        if "/" not in base:
            base = "std_msgs/Header" if base == "Header" else f"{pkg}/{base}"
        full = base if base.count("/") == 2 else base.replace("/", "/msg/")
        deps.append(full)
    return deps


def schema_text(type_name: str) -> str:
    """rosbag2's concatenated ros2msg definition of a type and all it depends on."""
    root = msg_text(type_name)
    parts, seen, todo = [root], {type_name}, _dependencies(type_name.split("/")[0], root)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = msg_text(dep)
        pkg, _, name = dep.split("/")
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{text}")
        todo.extend(_dependencies(pkg, text))
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"


@dataclass
class TopicStats:
    type_name: str
    qos: str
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
        self._closed = False
        self._open()

    def _open(self) -> None:
        name = f"{self.folder.name}_{len(self.files)}.mcap"
        self.files.append(_File(name))
        self._stream = open(self.folder / name, "wb")
        self._writer = Writer(self._stream, chunk_size=self.chunk_size,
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

    def _register(self, topic: str, type_name: str, qos_yaml: str) -> None:
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding="ros2msg", data=schema_text(type_name).encode())
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
            metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": type_hash(type_name)})

    def add_topic(self, topic: str, type_name: str, qos_yaml: str) -> None:
        if topic in self._channels:
            return
        self._register(topic, type_name, qos_yaml)
        self._topic_types[topic] = (type_name, qos_yaml)
        self.topics[topic] = TopicStats(type_name, qos_yaml)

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
                                    "type_description_hash": type_hash(s.type_name)},
                 "message_count": s.written} for t, s in self.topics.items()],
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [f.path for f in self.files],
            "files": [{"path": f.path,
                       "starting_time": {"nanoseconds_since_epoch": f.start or 0},
                       "duration": {"nanoseconds": (f.end or 0) - (f.start or 0)},
                       "message_count": f.count} for f in self.files],
            "custom_data": None, "ros_distro": "jazzy"}}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        text = self._finish_file()
        (self.folder / "metadata.yaml").write_text(text)


def _file_index(path: Path) -> tuple[int, str]:
    m = re.search(r"_(\d+)\.mcap$", path.name)
    return (int(m.group(1)) if m else 0, path.name)


def bag_files(path: Path | str) -> list[Path]:
    """The .mcap files of a bag (a folder, in split order, or one file). Raises BagError."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.mcap"), key=_file_index)
        if not files:
            raise BagError(f"{path}: no .mcap file in this folder")
    elif not path.exists():
        raise BagError(f"{path}: no such bag")
    else:
        files = [path]
    for file in files:
        if file.stat().st_size == 0:
            raise BagError(f"{file}: empty file")
    return files


def bag_file(path: Path | str) -> Path:
    """The first .mcap file of a bag given as a folder or a file. Raises BagError."""
    return bag_files(path)[0]


def iter_records(path: Path | str) -> Iterator[tuple[Schema, Channel, Message]]:
    """Every message of a bag in file order, also from a file whose writer was killed.

    Files are read record by record; a truncated file (killed writer) yields everything
    up to its last complete chunk. Raises BagError for files that are not MCAP at all.
    """
    for file in bag_files(path):
        with open(file, "rb") as stream:
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            try:
                for record in StreamReader(stream, skip_magic=False, emit_chunks=False).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        channel = channels[record.channel_id]
                        yield schemas.get(channel.schema_id), channel, record
            except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:
                if not schemas and not channels:
                    raise BagError(f"{file}: not a readable MCAP file ({exc})") from None
                # truncated tail (killed writer): keep what was complete


def read_messages(path: Path | str, topics: set[str] | None = None):
    """Decoded (topic, log_time_ns, message) for the given topics, via mcap_ros2."""
    from mcap_ros2.decoder import DecoderFactory
    factory = DecoderFactory()
    decoders: dict[str, object] = {}   # by topic: channel ids are per file
    for schema, channel, message in iter_records(path):
        if topics is not None and channel.topic not in topics:
            continue
        decoder = decoders.get(channel.topic)
        if decoder is None:
            decoder = decoders[channel.topic] = factory.decoder_for("cdr", schema)
        yield channel.topic, message.log_time, decoder(message.data)


def recover(src: Path | str, dst: Path | str) -> int:
    """Rewrite what a killed recorder left into a complete, indexed bag. Returns messages."""
    dst = Path(dst)
    writer = None
    count = 0
    for schema, channel, message in iter_records(src):
        if writer is None:
            writer = BagWriter(dst)
        if channel.topic not in writer.topics:
            writer.add_topic(channel.topic, schema.name, channel.metadata.get("offered_qos_profiles", ""))
        writer.write(channel.topic, message.data, message.log_time, message.publish_time)
        count += 1
    if writer is None:
        raise BagError(f"{src}: no complete message to recover")
    writer.close()
    return count
