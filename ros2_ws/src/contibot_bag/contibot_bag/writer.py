"""Writing a bag: MCAP files as rosbag2 lays them out (mcap's Writer), and metadata.yaml."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import CompressionType, Writer

from .errors import BagError, one_line
from .schema import schema_text, type_hash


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
