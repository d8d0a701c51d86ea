"""Tolerant reading of MCAP files (``docs/bags.md``, "Reading").

:func:`scan` walks the records sequentially and stops cleanly at a truncated or garbage tail
(a SIGKILL or power cut); the whole records of a truncated last chunk are salvaged (of a
compressed one: those in its whole zstd / lz4 blocks). :func:`read_summary` uses the summary
of a complete file and falls back to the scan; :func:`iter_messages` reads in log-time order
through the message indexes when the file is complete and indexed, and in file order
otherwise (as rosbag2's mcap plugin does). Chunks may be uncompressed, zstd or lz4 (every
compression MCAP defines); one that does not decompress is a damaged record.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import io
import os
import struct
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Header, Message, Metadata, Schema, Statistics

MAGIC = b'\x89MCAP0\r\n'
_MSG_BODY = struct.Struct('<HIQQ')
_REC = struct.Struct('<BQ')
_VALID_OPCODES = {int(op) for op in Opcode}


class McapError(ValueError):
    """A file is not MCAP or cannot be read; the message names the file and the reason."""


def check_magic(path: str) -> None:
    """McapError naming ``path`` unless it starts with the MCAP magic."""
    try:
        with open(path, 'rb') as f:
            head = f.read(len(MAGIC))
    except OSError as exc:
        raise McapError(f'{path}: cannot read ({exc.strerror})') from None
    if not head:
        raise McapError(f'{path}: empty file, not an MCAP file')
    if head != MAGIC[:len(head)] or len(head) < len(MAGIC):
        raise McapError(f'{path}: not an MCAP file (bad magic {head[:8]!r})')


@dataclass
class ScanResult:
    """What a sequential scan found (``truncated``: the file ends before a Footer)."""

    header: Optional[Header] = None
    schemas: Dict[int, Schema] = field(default_factory=dict)
    channels: Dict[int, Channel] = field(default_factory=dict)
    metadata: List[Metadata] = field(default_factory=list)
    truncated: bool = False
    salvaged_partial_chunk: bool = False
    valid_bytes: int = 0


def _parse(opcode: int, body: bytes) -> Any:
    stream = ReadDataStream(io.BytesIO(body))
    kinds = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
             Opcode.METADATA: Metadata}
    return kinds[opcode].read(stream)


def _chunk_records(data: bytes, res: ScanResult) -> Iterator[Message]:
    """Messages of an uncompressed chunk payload, stopping at the first incomplete record."""
    pos, end = 0, len(data)
    view = memoryview(data)
    while pos + 9 <= end:
        opcode, length = _REC.unpack_from(data, pos)
        body_end = pos + 9 + length
        if body_end > end or opcode not in _VALID_OPCODES:
            return
        if opcode == Opcode.MESSAGE:
            cid, seq, log_time, pub_time = _MSG_BODY.unpack_from(data, pos + 9)
            yield Message(channel_id=cid, sequence=seq, log_time=log_time,
                          publish_time=pub_time, data=bytes(view[pos + 31:body_end]))
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            rec = _parse(opcode, bytes(view[pos + 9:body_end]))
            (res.schemas if opcode == Opcode.SCHEMA else res.channels)[rec.id] = rec
        pos = body_end


def _chunk_payload(body: bytes) -> Tuple[str, int, bytes]:
    """(compression, declared data length, available data) of a Chunk record body."""
    (clen,) = struct.unpack_from('<I', body, 28)
    compression = body[32:32 + clen].decode('utf-8', 'replace')
    (dlen,) = struct.unpack_from('<Q', body, 32 + clen)
    return compression, dlen, body[40 + clen:40 + clen + dlen]


def _inflate(compression: str, data: bytes, size: int) -> bytes:
    """A chunk's records from its payload (MCAP's compressions: '', zstd, lz4); McapError
    when the compression is unknown or the payload does not decompress to ``size`` bytes."""
    if compression == '':
        return data
    try:
        if compression == 'zstd':
            import zstandard
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == 'lz4':
            import lz4.frame
            out = lz4.frame.decompress(data)
        else:
            raise McapError(f'unsupported chunk compression {compression!r}')
    except McapError:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd / lz4 errors: a damaged chunk
        raise McapError(f'a {compression} chunk does not decompress ({exc})') from None
    if len(out) != size:
        raise McapError(f'a {compression} chunk holds {len(out)} bytes, its header says {size}')
    return out


def _inflate_partial(compression: str, data: bytes) -> bytes:
    """As much of a truncated chunk's payload as decompresses (whole zstd / lz4 blocks)."""
    if compression == '':
        return data
    try:
        if compression == 'zstd':
            import zstandard
            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        if compression == 'lz4':
            import lz4.frame
            return lz4.frame.LZ4FrameDecompressor().decompress(data)
    except Exception:  # noqa: BLE001 - nothing whole in it
        pass
    return b''


def scan(path: str, res: Optional[ScanResult] = None, salvage: bool = True
         ) -> Iterator[Message]:
    """Yield every whole message of ``path`` in file order; fill ``res`` as records appear.

    Stops at the first truncated or invalid record (``res.truncated``); with ``salvage`` the
    whole messages of a truncated uncompressed last chunk are still yielded.
    """
    res = ScanResult() if res is None else res
    check_magic(path)
    with open(path, 'rb') as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(len(MAGIC))
        pos = len(MAGIC)
        while True:
            head = f.read(9)
            if len(head) < 9:
                res.truncated = True
                return
            opcode, length = _REC.unpack(head)
            if opcode not in _VALID_OPCODES or opcode == 0:
                res.truncated = True
                return
            if pos + 9 + length > size:
                res.truncated = True
                if opcode == Opcode.CHUNK and salvage:
                    body = f.read(size - pos - 9)
                    if len(body) > 40:
                        try:
                            comp, _, avail = _chunk_payload(body)
                        except (struct.error, UnicodeDecodeError):
                            return
                        res.salvaged_partial_chunk = True
                        yield from _chunk_records(_inflate_partial(comp, avail), res)
                return
            body = f.read(length)
            pos += 9 + length
            if opcode == Opcode.CHUNK:
                comp, _, data = _chunk_payload(body)
                (usize,) = struct.unpack_from('<Q', body, 16)
                try:
                    records = _inflate(comp, data, usize)
                except McapError:
                    res.truncated = True          # a damaged chunk: stop as at a bad tail
                    return
                yield from _chunk_records(records, res)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                rec = _parse(opcode, body)
                (res.schemas if opcode == Opcode.SCHEMA else res.channels)[rec.id] = rec
            elif opcode == Opcode.HEADER:
                res.header = _parse(opcode, body)
            elif opcode == Opcode.METADATA:
                res.metadata.append(_parse(opcode, body))
            elif opcode == Opcode.MESSAGE:
                cid, seq, log_time, pub_time = _MSG_BODY.unpack_from(body, 0)
                yield Message(channel_id=cid, sequence=seq, log_time=log_time,
                              publish_time=pub_time, data=body[22:])
            elif opcode == Opcode.DATA_END:
                res.valid_bytes = pos
            elif opcode == Opcode.FOOTER:
                tail = f.read(len(MAGIC))
                res.truncated = tail != MAGIC
                return
            res.valid_bytes = max(res.valid_bytes, pos)


@dataclass
class FileSummary:
    """A file's header, schemas, channels, statistics and ``rosbag2`` records."""

    path: str
    header: Optional[Header]
    schemas: Dict[int, Schema]
    channels: Dict[int, Channel]
    statistics: Optional[Statistics]
    metadata: List[Metadata]
    complete: bool          # Footer + summary present and readable
    indexed: bool           # every chunk has message indexes (log-time order possible)
    chunk_indexes: List[ChunkIndex] = field(default_factory=list)

    def rosbag2_record(self) -> Optional[str]:
        """The last ``rosbag2`` record's ``serialized_metadata`` (last one wins), or None."""
        for m in reversed(self.metadata):
            if m.name == 'rosbag2' and 'serialized_metadata' in m.metadata:
                return m.metadata['serialized_metadata']
        return None


def read_summary(path: str) -> FileSummary:
    """The summary of a complete file, else what a full scan finds (counts included)."""
    check_magic(path)
    from mcap.reader import make_reader
    try:
        with open(path, 'rb') as f:
            reader = make_reader(f)
            header = reader.get_header()
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                metadata = list(reader.iter_metadata())
                indexed = all(ci.message_index_length > 0 for ci in summary.chunk_indexes) \
                    and (bool(summary.chunk_indexes) or not summary.statistics.message_count)
                return FileSummary(path, header, dict(summary.schemas),
                                   dict(summary.channels), summary.statistics, metadata,
                                   True, indexed, list(summary.chunk_indexes))
    except Exception:  # noqa: BLE001 - any damage means: fall back to the scan
        pass
    res = ScanResult()
    counts: Dict[int, int] = {}
    start = end = 0
    n = 0
    for msg in scan(path, res):
        counts[msg.channel_id] = counts.get(msg.channel_id, 0) + 1
        if n == 0:
            start = end = msg.log_time
        start, end = min(start, msg.log_time), max(end, msg.log_time)
        n += 1
    stats = Statistics(message_count=n, schema_count=len(res.schemas),
                       channel_count=len(res.channels), attachment_count=0,
                       metadata_count=len(res.metadata), chunk_count=0,
                       message_start_time=start, message_end_time=end,
                       channel_message_counts=counts)
    return FileSummary(path, res.header, res.schemas, res.channels, stats, res.metadata,
                       False, False)


def iter_messages(path: str, topics: Optional[Sequence[str]] = None,
                  start_time: Optional[int] = None, summary: Optional['FileSummary'] = None
                  ) -> Iterator[Tuple[Channel, Optional[Schema], Message]]:
    """(channel, schema, message) of one file: log-time order when indexed, else file order.

    With a summary and chunk indexes, chunks are read in start-time order (skipping those
    without a wanted channel) and merged by log time, as mcap's ``LogTimeOrder`` does;
    otherwise the file is scanned in file order (rosbag2 without message indexes).
    """
    s = read_summary(path) if summary is None else summary
    wanted = None if topics is None else set(topics)
    if not (s.complete and s.chunk_indexes):
        res = ScanResult()
        for msg in scan(path, res):
            channel = res.channels.get(msg.channel_id)
            if channel is None or (wanted is not None and channel.topic not in wanted):
                continue
            if start_time is not None and msg.log_time < start_time:
                continue
            yield channel, res.schemas.get(channel.schema_id), msg
        return
    ids = {cid for cid, ch in s.channels.items() if wanted is None or ch.topic in wanted}
    chunks = sorted(s.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
    heap: List[Tuple[int, int, Message]] = []
    seq = 0
    scratch = ScanResult()
    with open(path, 'rb') as f:
        for ci in chunks:
            if not ids.intersection(ci.message_index_offsets):
                continue
            if start_time is not None and ci.message_end_time < start_time:
                continue
            while heap and heap[0][0] <= ci.message_start_time:
                msg = heapq.heappop(heap)[2]
                ch = s.channels[msg.channel_id]
                yield ch, s.schemas.get(ch.schema_id), msg
            f.seek(ci.chunk_start_offset + 9)
            body = f.read(ci.chunk_length - 9)
            comp, _, data = _chunk_payload(body)
            try:
                records = _inflate(comp, data, ci.uncompressed_size)
            except McapError as exc:
                raise McapError(f'{path}: chunk at offset {ci.chunk_start_offset}: {exc}') \
                    from None
            for msg in _chunk_records(records, scratch):
                if msg.channel_id in ids and (start_time is None or msg.log_time >= start_time):
                    heapq.heappush(heap, (msg.log_time, seq, msg))
                    seq += 1
    while heap:
        msg = heapq.heappop(heap)[2]
        ch = s.channels[msg.channel_id]
        yield ch, s.schemas.get(ch.schema_id), msg
