"""Reading a bag: its summary and its messages, checked (mcap's reader for intact files)."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.summary import Summary

from .errors import RECOVER_HINT, BagError, one_line
from .layout import BagLayout, bag_layout
from .records import Cut, Damage, FileEnd, FileReader, check_file, walk


def _damage(exc: Exception) -> Damage:
    """What mcap raised on a file, as damage: mcap raises what it meets on bytes it cannot
    parse (its own errors, struct's, zstd's, lz4's, a channel or schema id missing from
    the summary), and all of it means the same here."""
    return Damage(f"mcap cannot read it ({type(exc).__name__}: {one_line(exc)})")


def _library_messages(path: Path, topics: set[str] | None, starting_at: int | None):
    """The messages of a complete, checked file, read by mcap's SeekingReader through the
    file's summary (chunk indexes; chunks without a wanted topic are skipped), chunk CRCs
    validated, in file order. Damage for anything mcap cannot read (the file changed since
    it was checked, or a foreign writer's file without CRCs)."""
    with open(path, "rb") as stream:
        try:
            reader = make_reader(stream, validate_crcs=True)
            messages = iter(reader.iter_messages(topics=sorted(topics) if topics is not None else None,
                                                 log_time_order=False, starting_at=starting_at))
        except Exception as exc:  # noqa: BLE001 - see _damage
            raise _damage(exc) from None
        while True:
            try:
                item = next(messages)
            except StopIteration:
                return
            except Exception as exc:  # noqa: BLE001 - see _damage
                raise _damage(exc) from None
            yield item


def _file_records(f: FileReader, end: FileEnd | None, topics: set[str] | None = None,
                  starting_at: int | None = None) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Messages of one checked file, optionally of some topics only and from a log time on.

    A complete file is read by mcap (_library_messages). A file with no end (a killed
    writer's) has no summary to be read by, and mcap's linear reader raises at the cut
    without saying where the last complete record ended: that file is walked by hand,
    up to its last complete record."""
    if end is None:
        for item in walk(f, f.size, unfinished=True):
            if (topics is None or item[1].topic in topics) and (starting_at is None or item[2].log_time >= starting_at):
                yield item
        return
    count = 0
    for item in _library_messages(f.path, topics, starting_at):
        count += 1
        yield item
    if topics is None and starting_at is None and end.message_count is not None and count != end.message_count:
        raise Damage(f"holds {count} messages, its statistics say {end.message_count}")


def _open_checked(file: Path, complete: bool) -> tuple[FileReader, FileEnd | None]:
    """The file, its structure and CRCs checked (hand-written: mcap's SeekingReader checks
    neither the summary CRC nor the data section's, and its linear reader checks the latter
    only after it has yielded every message)."""
    try:
        f = FileReader(file)
    except OSError as exc:
        raise BagError(f"{file}: cannot be read ({exc.strerror})") from None
    try:
        return f, check_file(f, complete)
    except (Damage, Cut) as exc:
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
        except (Damage, Cut) as exc:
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
        except Exception as exc:  # noqa: BLE001 - see _damage
            raise _damage(exc) from None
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
                        raise Damage(f"statistics count messages on channel {channel_id}, defined nowhere")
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
        except (Damage, Cut) as exc:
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
    """Decoded (topic, log_time_ns, message) for the given topics, checked as iter_records
    checks them, decoded by mcap_ros2's DecoderFactory with one decoder per topic (what mcap's
    ``iter_decoded_messages`` caches per channel; a split bag numbers its channels per file)."""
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
