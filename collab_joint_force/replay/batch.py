"""Runs of bag messages as columns, for the offline path (:mod:`.reprocess`).

:func:`read_runs` yields the messages of some topics in exactly the order
:meth:`.storage.Bag.messages` yields them (file by file, log-time order, ties in file order),
a chunk at a time, as columns (:class:`Rows`): for a complete, indexed file whose chunks do
not overlap in time (what this package's recorder and rosbag2 write), the message indexes
after each chunk give the (log_time, offset) of every wanted message and numpy gathers the
record fields, with no record parsed in Python (:meth:`Rows.matrix` then hands a run of
equal-length payloads to the batch CDR decoders of :mod:`.cdr`). Any other file (unindexed,
truncated, overlapping chunks, a damaged index) goes through ``Bag.messages`` in runs of
:data:`RUN`.

:func:`write_rows` is ``BagWriter.write`` for a whole run (byte-identical files).
"""

from __future__ import annotations

from operator import itemgetter
import struct
import time
from typing import Any, Dict, Iterator, List, Optional, Sequence

import numpy as np

from collab_joint_force.bag.mcap_read import _chunk_payload, _inflate, read_summary
from collab_joint_force.bag.storage import Bag, BagWriter

RUN = 8192                    # messages per run on the fallback path
_MESSAGE, _MESSAGE_INDEX = 0x05, 0x07


def _pick(items: List[Any], order: List[int]) -> List[Any]:
    """``[items[i] for i in order]`` at C speed."""
    if len(order) > 1:
        return list(itemgetter(*order)(items))
    return [items[i] for i in order]


class Rows:
    """Messages in order, as parallel lists.

    ``topic`` [str], ``log_time`` / ``publish_time`` [ns], ``data`` (CDR bytes), ``origin``:
    the index, within the run read from the bag, of the input a message descends from
    (outputs inherit it).
    """

    __slots__ = ('topic', 'log_time', 'publish_time', 'origin', 'data')

    def __init__(self, topic: List[str], log_time: List[int], publish_time: List[int],
                 origin: List[int], data: List[bytes]) -> None:
        self.topic, self.log_time, self.publish_time = topic, log_time, publish_time
        self.origin, self.data = origin, data

    def __len__(self) -> int:
        return len(self.topic)

    @staticmethod
    def empty() -> 'Rows':
        """No messages."""
        return Rows([], [], [], [], [])

    def lengths(self) -> np.ndarray:
        """Payload lengths [bytes], (N,)."""
        return np.fromiter(map(len, self.data), dtype=np.int64, count=len(self))

    def matrix(self, rows: Sequence[int], width: int) -> np.ndarray:
        """Payloads of ``rows`` (all ``width`` bytes long) as a (len(rows), width) uint8 array."""
        order = list(rows)
        joined = b''.join(self.data if len(order) == len(self) else _pick(self.data, order))
        return np.frombuffer(joined, dtype=np.uint8).reshape(len(order), width)

    def take(self, rows: Sequence[int]) -> 'Rows':
        """The given rows, in the given order."""
        order = list(rows)
        return Rows(_pick(self.topic, order), _pick(self.log_time, order),
                    _pick(self.publish_time, order), _pick(self.origin, order),
                    _pick(self.data, order))

    @staticmethod
    def concat(parts: Sequence['Rows']) -> 'Rows':
        """The rows of ``parts`` one after the other."""
        out = Rows.empty()
        for p in parts:
            out.topic += p.topic
            out.log_time += p.log_time
            out.publish_time += p.publish_time
            out.origin += p.origin
            out.data += p.data
        return out

    def by_origin(self) -> 'Rows':
        """Stable-sorted by origin: each input followed by what descends from it."""
        origin = np.asarray(self.origin, dtype=np.int64)
        if len(origin) < 2 or (origin[1:] >= origin[:-1]).all():
            return self
        return self.take(np.argsort(origin, kind='stable').tolist())


def _fast_file(path: str, topics: Sequence[str]) -> Optional[List[tuple]]:
    """The wanted chunks of an indexed file whose chunks do not overlap, else None."""
    s = read_summary(path)
    if not (s.complete and s.indexed and s.chunk_indexes):
        return None
    wanted = set(topics)
    ids = {cid: ch.topic for cid, ch in s.channels.items() if ch.topic in wanted}
    chunks = sorted(s.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
    chunks = [c for c in chunks if ids.keys() & c.message_index_offsets.keys()]
    end = None
    for c in chunks:
        if end is not None and c.message_start_time < end:
            return None            # overlapping chunks: leave the merge to Bag.messages
        end = c.message_end_time if end is None else max(end, c.message_end_time)
    return [(c, ids) for c in chunks]


def _chunk_rows(f: object, ci: object, ids: dict) -> Optional[Rows]:
    """The wanted messages of one chunk in log-time order (ties: record order), or None."""
    f.seek(ci.chunk_start_offset)
    blob = f.read(ci.chunk_length + ci.message_index_length)
    comp, _, payload = _chunk_payload(blob[9:ci.chunk_length])
    data = _inflate(comp, payload, ci.uncompressed_size)
    times, offsets, chans = [], [], []
    for cid, off in ci.message_index_offsets.items():
        if cid not in ids:
            continue
        pos = off - ci.chunk_start_offset
        op, _, ch, nbytes = struct.unpack_from('<BQHI', blob, pos)
        if op != _MESSAGE_INDEX or ch != cid or pos + 15 + nbytes > len(blob):
            return None
        pairs = np.frombuffer(blob, dtype='<u8', count=nbytes // 8, offset=pos + 15)
        times.append(pairs[0::2])
        offsets.append(pairs[1::2])
        chans.append(np.full(nbytes // 16, cid, dtype=np.int64))
    t = np.concatenate(times).astype(np.int64)
    if not len(t):
        return Rows.empty()
    o = np.concatenate(offsets).astype(np.int64)
    c = np.concatenate(chans)
    order = np.lexsort((o, t))
    t, o, c = t[order], o[order], c[order]
    buf = np.frombuffer(data, dtype=np.uint8)
    if o.min() < 0 or o.max() + 31 > len(buf):
        return None
    head = buf[o[:, None] + np.arange(31)]
    rec_len = np.ascontiguousarray(head[:, 1:9]).view('<u8')[:, 0].astype(np.int64)
    chan = np.ascontiguousarray(head[:, 9:11]).view('<u2')[:, 0]
    log_time = np.ascontiguousarray(head[:, 15:23]).view('<u8')[:, 0].astype(np.int64)
    pub_time = np.ascontiguousarray(head[:, 23:31]).view('<u8')[:, 0].astype(np.int64)
    if (head[:, 0] != _MESSAGE).any() or (chan != c).any() or (log_time != t).any() \
            or (rec_len < 22).any() or (o + 9 + rec_len > len(buf)).any():
        return None
    topics = ([ids[int(c[0])]] * len(c) if len(ids) == 1 else
              _pick([ids.get(x, '') for x in range(max(ids) + 1)], c.tolist()))
    starts, ends = (o + 31).tolist(), (o + 9 + rec_len).tolist()
    return Rows(topics, log_time.tolist(), pub_time.tolist(), list(range(len(t))),
                [data[a:b] for a, b in zip(starts, ends)])


def read_runs(bag: Bag, topics: Sequence[str]) -> Iterator[Rows]:
    """The messages of ``topics`` in ``bag.messages(topics)`` order, in runs (see module doc).

    ``origin`` counts from 0 within each run.
    """
    names = list(topics)
    for path in bag.files:
        plan = _fast_file(path, names) if names else None
        done = 0
        if plan is not None:
            with open(path, 'rb') as f:
                for ci, ids in plan:
                    rows = _chunk_rows(f, ci, ids)
                    if rows is None:      # a damaged index: the rest the slow way
                        break
                    done += len(rows)
                    yield rows
                else:
                    continue
        yield from _slow_runs(path, names, done)


def _slow_runs(path: str, topics: Sequence[str], skip: int) -> Iterator[Rows]:
    """Runs of :func:`.mcap_read.iter_messages` (what ``Bag.messages`` reads), after ``skip``."""
    from collab_joint_force.bag.mcap_read import iter_messages
    run = Rows.empty()
    for channel, _, msg in iter_messages(path, topics):
        if skip:
            skip -= 1
            continue
        run.topic.append(channel.topic)
        run.log_time.append(msg.log_time)
        run.publish_time.append(msg.publish_time)
        run.origin.append(len(run.origin))
        run.data.append(msg.data)
        if len(run) >= RUN:
            yield run
            run = Rows.empty()
    if len(run):
        yield run


# ====================================================================================== writing
_HEAD = np.dtype([('op', 'u1'), ('len', '<u8'), ('ch', '<u2'), ('seq', '<u4'), ('log', '<u8'),
                  ('pub', '<u8')])          # a Message record's 31-byte head, packed


def write_rows(writer: BagWriter, ids: Dict[str, int], rows: Rows) -> None:
    """``writer.write(ids[topic], log_time, data, publish_time)`` for every row, in order.

    The same file, byte for byte (records, chunk boundaries, message indexes, statistics,
    metadata), at a fraction of the cost: the records of a run are packed with numpy and
    appended to the open chunk at once, cut where ``write`` would close the chunk or introduce
    a channel. This reaches into ``BagWriter`` / ``McapFileWriter`` state (``_chunk``,
    ``_index``, the counters) that ``write`` keeps; a writer that splits files takes the
    message-by-message path.
    """
    k = len(rows)
    if not k:
        return
    datas, log_times, pubs = rows.data, rows.log_time, rows.publish_time
    if writer.max_size or writer.max_duration:
        for topic, when, data, pub in zip(rows.topic, log_times, datas, pubs):
            writer.write(ids[topic], when, data, pub)
        return
    mw = writer.writer
    cid_of = {t: writer._channels[ids[t]] for t in set(rows.topic)}
    topic_of = {c: ids[t] for t, c in cid_of.items()}
    chans = list(map(cid_of.__getitem__, rows.topic))
    sizes = np.fromiter(map(len, datas), dtype=np.int64, count=k) + 31
    head = np.empty(k, dtype=_HEAD)
    head['op'] = _MESSAGE
    head['len'] = sizes - 9
    head['ch'] = chans
    head['seq'] = 0
    head['log'] = log_times
    head['pub'] = pubs
    heads = head.tobytes()
    cols = (head['ch'].astype(np.int64), head['log'].astype(np.int64), topic_of)
    fresh = {c for c in set(chans) if c not in mw._written_channels}
    starts = sorted(chans.index(c) for c in fresh)
    i = 0
    while i < k:
        if chans[i] not in mw._written_channels:
            mw._introduce(chans[i])
        end = next((s for s in starts if s > i), k)     # next channel to introduce
        base = len(mw._chunk)
        cum = base + np.cumsum(sizes[i:end])
        full = int(np.searchsorted(cum, mw.chunk_size, side='left'))
        j = min(end, i + full + 1)                      # rows i..j-1 go into this chunk
        offsets = np.concatenate(([base], cum[:j - i - 1]))
        _append(writer, mw, i, j, offsets, cols, datas, heads)
        if len(mw._chunk) >= mw.chunk_size:
            mw.close_chunk()
        i = j


def _append(writer: BagWriter, mw: Any, i: int, j: int, offsets: np.ndarray,
            cols: tuple, datas: List[bytes], heads: bytes) -> None:
    """Rows i..j-1 into the open chunk, as j - i calls of ``write`` would put them."""
    n = j - i
    parts: List[bytes] = [b''] * (2 * n)
    parts[0::2] = [heads[p:p + 31] for p in range(31 * i, 31 * j, 31)]
    parts[1::2] = datas[i:j]
    chan_arr, log_arr, topic_of = cols
    ch, lt = chan_arr[i:j], log_arr[i:j]
    for cid in np.unique(ch).tolist():
        sel = ch == cid
        pairs = np.empty((int(np.count_nonzero(sel)), 2), dtype=np.int64)
        pairs[:, 0], pairs[:, 1] = lt[sel], offsets[sel]
        entries = mw._index.get(cid)
        if entries is None:
            entries = mw._index[cid] = []
        entries += pairs.ravel().tolist()
        mw.channel_counts[cid] = mw.channel_counts.get(cid, 0) + len(pairs)
        writer.topics[topic_of[cid]].message_count += len(pairs)
    mw._chunk += b''.join(parts)
    lo, hi = int(lt.min()), int(lt.max())
    if mw._chunk_msgs == 0:
        mw._chunk_start, mw._chunk_end = lo, hi
        mw._chunk_opened = time.monotonic()
    else:
        mw._chunk_start, mw._chunk_end = min(mw._chunk_start, lo), max(mw._chunk_end, hi)
    mw._chunk_msgs += n
    if mw.message_count == 0:
        mw.start_time, mw.end_time = lo, hi
    else:
        mw.start_time, mw.end_time = min(mw.start_time, lo), max(mw.end_time, hi)
    mw.message_count += n
