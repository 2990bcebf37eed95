"""Recovery of a damaged or unfinished bag into a new, complete one.

Hand-written throughout: mcap's readers need an intact summary, or stop at the first
damaged record; recovery keeps every intact chunk whatever else is damaged or missing.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema

from .errors import BagError, one_line
from .layout import file_index, missing_files, read_metadata
from .records import (
    BLOCK,
    OPCODES,
    PARSE,
    Cut,
    Damage,
    FileReader,
    chunk_header_plausible,
    chunk_records,
    read_end,
)
from .writer import BagWriter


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
    files = sorted((src / n for n in names), key=file_index)
    if not files:
        raise BagError(f"{src}: no .mcap file in this folder")
    if not listed:
        notes.extend(f"{name} is missing" for name in missing_files(files))
    return files


def _next_chunk(f: FileReader, start: int, limit: int, offsets: list[int]) -> int | None:
    """Where the next chunk that reads intact starts, from start on (None: none)."""
    if offsets:                                   # the summary's chunk index is exact
        return next((o for o in offsets if o >= start), None)
    pos = start
    while pos < limit:
        block = f.read(pos, min(BLOCK + 41, limit - pos))
        i = block.find(b"\x06")
        while 0 <= i < BLOCK:
            q = pos + i
            if i + 41 <= len(block):
                length = int.from_bytes(block[i + 1:i + 9], "little")
                if q + 9 + length <= limit and chunk_header_plausible(block[i + 9:i + 41], length):
                    try:
                        chunk_records(f.read(q + 9, length))
                        return q
                    except Damage:
                        pass
            i = block.find(b"\x06", i + 1)
        pos += BLOCK
    return None


def _salvage_file(path: Path, notes: list[str]) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message of every intact chunk of one file, whatever else is damaged or missing."""
    try:
        f = FileReader(path)
    except OSError as exc:
        notes.append(f"{path.name} unreadable ({exc.strerror})")
        return
    try:
        if f.size == 0:
            notes.append(f"{path.name} is empty")
            return
        try:
            end = read_end(f)
        except (Cut, Damage):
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
                if op not in OPCODES and op < 0x80:
                    raise Damage("unknown opcode")
                records = []
                if op == Opcode.CHUNK:
                    records = chunk_records(f.read(b, e - b))
                    visited.add(pos)
                elif op in PARSE:
                    records = [PARSE[op](f.read(b, e - b))]
            except (Cut, Damage):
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
                    records = chunk_records(f.read(b, e - b))
                    yield from resolve(records)
            except (Cut, Damage):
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
