"""One MCAP file, written the way rosbag2_storage_mcap (Jazzy) writes it, and read tolerantly.

The layout (the package's own account is ``docs/bags.md``):

* Header profile ``ros2``; chunked, uncompressed (``compression=""``), 768 KiB chunks, chunk
  CRC 0, ``DataEnd.crc`` 0; one Schema per type and one Channel per topic, registered up front
  (they are repeated in the summary even with no message) but written *lazily*, inside the
  chunk holding the channel's first message; Message ``sequence = 0``; message indexes per
  chunk in channel order; summary = Schemas, Channels, Statistics (counting only written
  schemas / channels), ChunkIndexes, MetadataIndexes, SummaryOffsets, Footer with summary CRC.
* Storage presets with rosbag2's names and meaning (:data:`PRESETS`): ``none`` (the default,
  as rosbag2's: the layout above), ``fastwrite`` (no chunks, so no message index, and summary
  CRC 0), ``zstd_fast`` (zstd chunks, level -5 = mcap's "Fastest"), ``zstd_small`` (zstd
  level 19 = "Slowest", 4 MiB chunks). As mcap's writer does, a chunk below 1 KiB, or one that
  compression shrinks by less than 2 %, is stored uncompressed (``compression=""``).
* Before a Metadata record the open chunk is closed, as the C++ writer does.
* **Bounded loss.** A chunk is closed when it reaches ``chunk_size`` *or* when its first
  message is ``flush_period`` (default 1 s) old; :meth:`McapFileWriter.tick` checks the age
  from a timer, so idle topics are flushed too. Every closed chunk (and the Header + first
  metadata record) is ``write``-n, flushed and ``fsync``-ed, so a SIGKILL or a power cut loses
  at most the open chunk: the messages of the last ``flush_period`` plus one tick interval.
  Without chunks (``fastwrite``) the same policy applies to the buffered records. With
  compression a closed chunk is compressed and written in the writer's own thread (zstd
  releases the GIL), one at a time, so the caller is not stalled: a crash can then also lose
  the chunk being compressed.
* Reading (:func:`scan`, :func:`read_summary`, :func:`iter_messages`, tolerant of unindexed
  and truncated files, every MCAP chunk compression: none, zstd, lz4) lives in
  :mod:`.mcap_read` and is re-exported here.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace
import os
import struct
import time
import zlib
from typing import Any, BinaryIO, Dict, List, Optional, Tuple

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)

from .mcap_read import (check_magic, FileSummary, iter_messages, MAGIC, McapError,  # noqa: F401
                        read_summary, scan, ScanResult)

CHUNK_SIZE = 786432          # mcap C++ DefaultChunkSize, rosbag2's default
FLUSH_PERIOD = 1.0           # [s] oldest message age at which an open chunk is closed
LIBRARY = 'collab_joint_force mcap_io (rosbag2_storage_mcap layout)'
_MSG = struct.Struct('<BQHIQQ')          # opcode, record length, channel, sequence, times
#: as mcap's writer: smaller chunks, or ones compressed by less than 2 %, stay uncompressed
MIN_COMPRESSION_SIZE = 1024
MIN_COMPRESSION_RATIO = 1.02


@dataclass(frozen=True)
class WriterOptions:
    """How a file's records are laid out: rosbag2's MCAP writer options that matter here.

    ``compression``: '' or 'zstd' (with ``zstd_level``, mcap's levels: Fastest -5, Default 1,
    Slowest 19); ``chunked`` False writes the records straight into the data section (no
    chunk, message index or chunk index); ``summary_crc`` False writes Footer CRC 0.
    """

    chunk_size: int = CHUNK_SIZE
    compression: str = ''
    zstd_level: int = 1
    chunked: bool = True
    summary_crc: bool = True


#: rosbag2's ``--storage-preset-profile`` choices for MCAP, with the same meaning
PRESETS: Dict[str, WriterOptions] = {
    'none': WriterOptions(),
    'fastwrite': WriterOptions(chunked=False, summary_crc=False),
    'zstd_fast': WriterOptions(compression='zstd', zstd_level=-5),
    'zstd_small': WriterOptions(compression='zstd', zstd_level=19, chunk_size=4 * 1024 * 1024),
}
DEFAULT_PRESET = 'none'


def writer_options(preset: str = DEFAULT_PRESET, chunk_size: Optional[int] = None
                   ) -> WriterOptions:
    """A preset's options, ``chunk_size`` overriding its chunk size when given (> 0)."""
    if preset not in PRESETS:
        raise ValueError(f'unknown storage preset {preset!r}: use one of {", ".join(PRESETS)}')
    opts = PRESETS[preset]
    return replace(opts, chunk_size=int(chunk_size)) if chunk_size else opts


def _bytes(record: Any) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


class McapFileWriter:
    """Writes one ``.mcap`` file in rosbag2's layout with the bounded-loss flush policy.

    ``add_schema`` / ``add_channel`` register; ``write`` appends a message (the raw CDR bytes);
    ``tick`` closes a chunk that has become ``flush_period`` old; ``finish`` writes the summary.
    The file is created exclusively: an existing file is never overwritten.
    """

    def __init__(self, path: str, chunk_size: Optional[int] = None,
                 flush_period: float = FLUSH_PERIOD, fsync: bool = True,
                 profile: str = 'ros2', library: str = LIBRARY,
                 preset: str = DEFAULT_PRESET) -> None:
        self.path = str(path)
        self.options = writer_options(preset, chunk_size)
        self.chunk_size = self.options.chunk_size
        self._zstd: Any = None
        # compression (zstd releases the GIL) and the write run in a thread of their own, so
        # the caller (the recorder's callbacks) is not stalled: level 19 takes ~0.3 s for a
        # second of 3 x 1 kHz; one chunk at a time is in flight
        self._worker: Optional[ThreadPoolExecutor] = None
        self._inflight: Optional[Future] = None
        if self.options.compression == 'zstd':
            import zstandard
            self._zstd = zstandard.ZstdCompressor(level=self.options.zstd_level)
            self._worker = ThreadPoolExecutor(1, thread_name_prefix='mcap_chunk')
        self.flush_period = float(flush_period)
        self.fsync = fsync
        self._f: BinaryIO = open(self.path, 'xb')
        self._pos = 0
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self._written_schemas: set = set()
        self._written_channels: set = set()
        self._chunk = bytearray()
        self._chunk_msgs = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._chunk_opened = 0.0
        self._index: Dict[int, List[int]] = {}
        self._chunk_indexes: List[ChunkIndex] = []
        self._metadata_indexes: List[MetadataIndex] = []
        self.message_count = 0
        self.channel_counts: Dict[int, int] = {}
        self.start_time = 0
        self.end_time = 0
        self.chunk_count = 0
        self.metadata_count = 0
        self.closed = False
        self._emit(MAGIC + _bytes(Header(profile=profile, library=library)), sync=False)

    # ------------------------------------------------------------------ registration
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; it is written with the first message that uses it."""
        sid = len(self.schemas) + 1
        self.schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=bytes(data))
        return sid

    def add_channel(self, topic: str, schema_id: int, message_encoding: str = 'cdr',
                    metadata: Optional[Dict[str, str]] = None) -> int:
        """Register a channel; it is written with its first message."""
        cid = len(self.channels) + 1
        self.channels[cid] = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                                     metadata=dict(metadata or {}), schema_id=schema_id)
        return cid

    # ------------------------------------------------------------------ data
    @property
    def size(self) -> int:
        """Bytes written so far plus the open chunk."""
        return self._pos + len(self._chunk)

    def write(self, channel_id: int, log_time: int, data: bytes,
              publish_time: Optional[int] = None) -> None:
        """Append one message (``sequence = 0``) to the open chunk."""
        if channel_id not in self._written_channels:
            self._introduce(channel_id)
        chunk = self._chunk
        if self._chunk_msgs == 0:
            self._chunk_start = self._chunk_end = log_time
            self._chunk_opened = time.monotonic()
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        elif log_time > self._chunk_end:
            self._chunk_end = log_time
        entries = self._index.get(channel_id)
        if entries is None:
            entries = self._index[channel_id] = []
        entries.append(log_time)
        entries.append(len(chunk))
        chunk += _MSG.pack(Opcode.MESSAGE, 22 + len(data), channel_id, 0, log_time,
                           log_time if publish_time is None else publish_time)
        chunk += data
        self._chunk_msgs += 1
        if self.message_count == 0:
            self.start_time = self.end_time = log_time
        elif log_time < self.start_time:
            self.start_time = log_time
        elif log_time > self.end_time:
            self.end_time = log_time
        self.message_count += 1
        self.channel_counts[channel_id] = self.channel_counts.get(channel_id, 0) + 1
        if len(chunk) >= self.chunk_size:
            self.close_chunk()

    def _introduce(self, channel_id: int) -> None:
        channel = self.channels[channel_id]
        if channel.schema_id and channel.schema_id not in self._written_schemas:
            self._chunk += _bytes(self.schemas[channel.schema_id])
            self._written_schemas.add(channel.schema_id)
        self._chunk += _bytes(channel)
        self._written_channels.add(channel_id)

    def due(self, now: Optional[float] = None) -> bool:
        """True when the open chunk holds a message older than ``flush_period``."""
        now = time.monotonic() if now is None else now
        return self._chunk_msgs > 0 and now - self._chunk_opened >= self.flush_period

    def tick(self, now: Optional[float] = None) -> bool:
        """Close the open chunk when it is due (call at least every ``flush_period / 4``)."""
        if self.due(now):
            self.close_chunk()
            return True
        return False

    def _compress(self, data: bytes) -> Tuple[str, bytes]:
        """(compression, payload) of a chunk, as mcap's writer decides it."""
        if self._zstd is None or len(data) < MIN_COMPRESSION_SIZE:
            return '', data
        packed = self._zstd.compress(data)
        if len(data) < MIN_COMPRESSION_RATIO * len(packed):
            return '', data
        return 'zstd', packed

    def close_chunk(self) -> None:
        """Write the open chunk and its message indexes, flush and fsync (with compression:
        in the writer's thread, after the chunk before it; :meth:`drain` waits for it)."""
        if self._chunk_msgs == 0:
            return
        data, t0, t1, index = bytes(self._chunk), self._chunk_start, self._chunk_end, self._index
        self._chunk = bytearray()
        self._chunk_msgs = 0
        self._index = {}
        if not self.options.chunked:
            self._emit(data)
        elif self._worker is None:
            self._write_chunk(data, t0, t1, index)
        else:
            self.drain()          # one chunk in flight at most: what a crash can lose more
            self._inflight = self._worker.submit(self._write_chunk, data, t0, t1, index)

    def drain(self) -> None:
        """Wait until the chunk being compressed is written (its error, if any, raised here)."""
        if self._inflight is not None:
            done, self._inflight = self._inflight, None
            done.result()

    def _write_chunk(self, data: bytes, t0: int, t1: int, index: Dict[int, List[int]]) -> None:
        comp, payload = self._compress(data)
        record = _bytes(Chunk(compression=comp, data=payload, message_start_time=t0,
                              message_end_time=t1, uncompressed_crc=0,
                              uncompressed_size=len(data)))
        start = self._pos
        indexes = bytearray()
        offsets: Dict[int, int] = {}
        for cid in sorted(index):
            flat = index[cid]
            offsets[cid] = start + len(record) + len(indexes)
            n = len(flat) * 8
            indexes += struct.pack('<BQHI', Opcode.MESSAGE_INDEX, 6 + n, cid, n)
            indexes += struct.pack(f'<{len(flat)}Q', *flat)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
            chunk_length=len(record), message_index_offsets=offsets,
            message_index_length=len(indexes), compression=comp, compressed_size=len(payload),
            uncompressed_size=len(data)))
        self.chunk_count += 1
        self._emit(record + bytes(indexes))

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """Close the open chunk, then write a Metadata record (indexed in the summary)."""
        self.close_chunk()
        self.drain()
        record = _bytes(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=self._pos, length=len(record),
                                                    name=name))
        self.metadata_count += 1
        self._emit(record)

    def _emit(self, data: bytes, sync: bool = True) -> None:
        self._f.write(data)
        self._pos += len(data)
        self._f.flush()
        if sync and self.fsync:
            os.fsync(self._f.fileno())

    # ------------------------------------------------------------------ summary
    def statistics(self) -> Statistics:
        """The Statistics record as it would be written now."""
        return Statistics(
            message_count=self.message_count, schema_count=len(self._written_schemas),
            channel_count=len(self._written_channels), attachment_count=0,
            metadata_count=self.metadata_count, chunk_count=self.chunk_count,
            message_start_time=self.start_time, message_end_time=self.end_time,
            channel_message_counts=dict(self.channel_counts))

    def finish(self) -> None:
        """Close the chunk, write DataEnd, the summary, Footer and magic; close the file."""
        if self.closed:
            return
        self.close_chunk()
        self.drain()
        if self._worker is not None:
            self._worker.shutdown()
        self._emit(_bytes(DataEnd(data_section_crc=0)), sync=False)
        summary_start = self._pos
        summary = bytearray()
        offsets = []
        groups = [(Opcode.SCHEMA, [self.schemas[k] for k in sorted(self.schemas)]),
                  (Opcode.CHANNEL, [self.channels[k] for k in sorted(self.channels)]),
                  (Opcode.STATISTICS, [self.statistics()]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.METADATA_INDEX, self._metadata_indexes)]
        for opcode, records in groups:
            if not records:
                continue
            begin = len(summary)
            for r in records:
                summary += _bytes(r)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=len(summary) - begin))
        offset_start = summary_start + len(summary)
        for o in offsets:
            summary += _bytes(o)
        footer_head = struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(bytes(summary))) \
            if self.options.summary_crc else 0
        footer = _bytes(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                               summary_crc=crc))
        self._emit(bytes(summary) + footer + MAGIC)
        self._f.close()
        self.closed = True

    def abandon(self) -> None:
        """Close the file as it is (no summary), e.g. after a write error."""
        if not self.closed:
            if self._worker is not None:
                self._worker.shutdown()        # let a chunk in flight finish (or fail)
            self._f.close()
            self.closed = True
