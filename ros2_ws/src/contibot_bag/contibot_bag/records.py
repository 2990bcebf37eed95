"""MCAP records read defensively, by hand: what mcap's readers do not do.

mcap's SeekingReader checks neither the summary CRC nor the data section's CRC, and its
linear reader checks the latter only after it has yielded every message; neither reads a
file without a summary up to its last complete record (a killed recorder's file), nor
resynchronises after a damaged record. These are the checks and walks for those cases;
intact files are read with mcap itself (reading.py).
"""
from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema

from .errors import one_line

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4
_DATA_END_SIZE = 1 + 8 + 4
OPCODES = {int(op) for op in Opcode}
BLOCK = 1 << 20
_MAX_CHUNK = 1 << 32          # uncompressed bytes a chunk may declare


class Damage(Exception):
    """A complete record (or the layout of a file) that is not valid."""


class Cut(Exception):
    """The file ends inside a record."""


class _Cursor:
    """Reads one record's fields, never past its end."""

    def __init__(self, data: bytes, what: str) -> None:
        self.data, self.pos, self.what = data, 0, what

    def take(self, n: int) -> bytes:
        end = self.pos + n
        if end > len(self.data):
            raise Damage(f"{self.what} record: a field runs past the end of the record")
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
            raise Damage(f"{self.what} record: a string that is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        n = self.u32()
        end = self.pos + n
        if end > len(self.data):
            raise Damage(f"{self.what} record: a map runs past the end of the record")
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        if self.pos != end:
            raise Damage(f"{self.what} record: a map does not end where its length says")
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


PARSE = {Opcode.SCHEMA: _schema, Opcode.CHANNEL: _channel, Opcode.MESSAGE: _message}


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
                piece = reader.read(min(BLOCK, size + 1 - total))
                if not piece:
                    break
                parts.append(piece)
                total += len(piece)
            return b"".join(parts)
        except zstandard.ZstdError as exc:
            raise Damage(f"chunk: zstd data do not decompress ({one_line(exc)})") from None
    if kind == "lz4":
        import lz4.frame
        try:
            return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:
            raise Damage(f"chunk: lz4 data do not decompress ({one_line(exc)})") from None
    raise Damage(f"chunk: unknown compression {kind!r}")


def chunk_records(body: bytes) -> list:
    """Schemas, channels and messages of a chunk; Damage unless all of it is intact."""
    c = _Cursor(body, "chunk")
    c.u64(), c.u64()                              # message start and end time
    size, crc = c.u64(), c.u32()
    kind = c.string()
    data = c.take(c.u64())
    if size > _MAX_CHUNK:
        raise Damage(f"chunk: declares {size} uncompressed bytes")
    raw = _decompress(kind, data, size)
    if len(raw) != size:
        raise Damage(f"chunk: holds {len(raw)}{'+' if len(raw) > size else ''} bytes, declares {size}")
    if crc and zlib.crc32(raw) != crc:
        raise Damage("chunk: CRC of its records does not match")
    records, pos = [], 0
    while pos < len(raw):
        if pos + 9 > len(raw):
            raise Damage("chunk: a record header runs past the chunk")
        op, length = raw[pos], int.from_bytes(raw[pos + 1:pos + 9], "little")
        end = pos + 9 + length
        if end > len(raw):
            raise Damage("chunk: a record runs past the chunk")
        if op in PARSE:
            records.append(PARSE[op](raw[pos + 9:end]))
        elif op < 0x80:                           # 0x80-0xff: private records, skipped
            raise Damage(f"chunk: record opcode {op:#x} does not belong in a chunk")
        pos = end
    return records


def chunk_header_plausible(head: bytes, length: int) -> bool:
    """A cheap look at a candidate chunk record (its first 32 body bytes) when resyncing."""
    if len(head) < 32 or length < 40:
        return False
    size, kind_len = int.from_bytes(head[16:24], "little"), int.from_bytes(head[28:32], "little")
    if size > _MAX_CHUNK or kind_len not in (0, 3, 4):
        return False
    return True


class FileReader:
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
            raise Cut(f"the file ends at byte {pos + len(data)}")
        return data

    def record(self, pos: int, limit: int) -> tuple[int, int, int]:
        """(opcode, body start, end) of the record at pos; Cut if it runs past limit."""
        if pos + 9 > limit:
            raise Cut(f"a record header at byte {pos} runs past byte {limit}")
        head = self.read(pos, 9)
        end = pos + 9 + int.from_bytes(head[1:], "little")
        if end > limit:
            raise Cut(f"the record at byte {pos} runs past byte {limit}")
        return head[0], pos + 9, end

    def crc(self, start: int, end: int, value: int = 0) -> int:
        pos = start
        while pos < end:
            n = min(BLOCK, end - pos)
            value = zlib.crc32(self.read(pos, n), value)
            pos += n
        return value


@dataclass
class FileEnd:
    """What the footer and summary of a complete file say."""

    data_limit: int                     # where the data section ends
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    chunk_offsets: list[int]
    message_count: int | None


def read_end(f: FileReader) -> FileEnd:
    """Footer and summary. Cut: the file has no end (unfinished); Damage: a damaged end."""
    if f.size < 8 + _DATA_END_SIZE + _FOOTER_SIZE + 8 or f.read(f.size - 8, 8) != MAGIC:
        raise Cut("no closing MCAP magic")
    fpos = f.size - 8 - _FOOTER_SIZE
    foot = f.read(fpos, _FOOTER_SIZE)
    if foot[0] != Opcode.FOOTER or int.from_bytes(foot[1:9], "little") != 20:
        raise Damage("no valid footer before the closing magic")
    summary_start, offsets_start, crc = struct.unpack("<QQI", foot[9:])
    if summary_start and not 8 + _DATA_END_SIZE <= summary_start <= fpos:
        raise Damage(f"footer: summary start {summary_start} lies outside the file")
    if offsets_start and not (summary_start and summary_start <= offsets_start <= fpos):
        raise Damage(f"footer: summary offset start {offsets_start} lies outside the summary")
    if crc and zlib.crc32(foot[:_FOOTER_SIZE - 4], f.crc(summary_start, fpos) if summary_start else 0) != crc:
        raise Damage("summary CRC does not match")
    end = FileEnd(summary_start or fpos, {}, {}, [], None)
    pos = summary_start
    while summary_start and pos < fpos:
        try:
            op, b, e = f.record(pos, fpos)
        except Cut:
            raise Damage(f"summary: the record at byte {pos} runs into the footer") from None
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
                    raise Damage(f"summary: a chunk index points at byte {offset}, outside the data")
                end.chunk_offsets.append(offset)
            else:
                end.message_count = _Cursor(body, "statistics").u64()
        elif op not in (Opcode.ATTACHMENT_INDEX, Opcode.METADATA_INDEX, Opcode.SUMMARY_OFFSET) and op < 0x80:
            raise Damage(f"summary: record opcode {op:#x} does not belong in a summary")
        pos = e
    return end


def walk(f: FileReader, limit: int, unfinished: bool) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message of the data section [8, limit). Complete files: any flaw is Damage.
    Unfinished files (a killed writer): stops quietly at a record the file ends inside."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    pos = 8
    while pos < limit:
        try:
            op, b, e = f.record(pos, limit)
        except Cut as exc:
            if unfinished:
                return
            raise Damage(f"{exc} (the end of the data section)") from None
        if pos == 8 and op != Opcode.HEADER:
            raise Damage("the first record is not an MCAP header")
        if op in (Opcode.DATA_END, Opcode.FOOTER):
            if not unfinished:
                raise Damage(f"a {Opcode(op).name.lower()} record at byte {pos}, before the end of the data")
            if op == Opcode.DATA_END:
                crc = _Cursor(f.read(b, e - b), "data end").u32()
                if crc and f.crc(0, pos) != crc:
                    raise Damage("data section CRC does not match")
            return
        if op in PARSE or op == Opcode.CHUNK:
            try:
                body = f.read(b, e - b)
            except Cut as exc:                   # the file shrank while read
                raise Damage(str(exc)) from None
            try:
                records = chunk_records(body) if op == Opcode.CHUNK else [PARSE[op](body)]
            except Damage as exc:
                raise Damage(f"{exc} (record at byte {pos})") from None
        elif op not in OPCODES and op < 0x80:
            raise Damage(f"unknown record opcode {op:#x} at byte {pos}")
        else:
            records = []
        for rec in records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                if rec.schema_id and rec.schema_id not in schemas:
                    raise Damage(f"channel {rec.topic} refers to schema {rec.schema_id}, defined nowhere before it")
                channels[rec.id] = rec
            else:
                channel = channels.get(rec.channel_id)
                if channel is None:
                    raise Damage(f"a message on channel {rec.channel_id}, defined nowhere before it")
                yield schemas.get(channel.schema_id), channel, rec
        pos = e


def check_file(f: FileReader, complete: bool) -> FileEnd | None:
    """Structure and CRCs of one file, before any of it is read: its end (None: it has
    none, a killed writer's file, allowed unless complete), the data-end record where the
    footer says, the data section's CRC. Damage otherwise."""
    if f.read(0, min(8, f.size)) != MAGIC:
        raise Damage("not an MCAP file (no MCAP magic at its start)")
    try:
        end = read_end(f)
    except Cut:
        if complete:
            raise Damage("the file is cut short (no footer and closing magic)") from None
        return None
    data_end = end.data_limit - _DATA_END_SIZE
    tail = f.read(data_end, _DATA_END_SIZE)
    if tail[0] != Opcode.DATA_END or int.from_bytes(tail[1:9], "little") != 4:
        raise Damage("no data-end record where the footer says the data section ends")
    crc = int.from_bytes(tail[9:], "little")
    if crc and f.crc(0, data_end) != crc:
        raise Damage("data section CRC does not match")
    return end
