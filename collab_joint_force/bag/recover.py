"""Rebuild a bag after a SIGKILL or power cut, like ``ros2 bag reindex`` / ``mcap recover``.

A killed recorder leaves files without summary and no metadata.yaml (``docs/bags.md``, "Crash
safety and recovery"). :func:`recover` rewrites every file that lacks its summary from a
sequential scan (:func:`.mcap_read.scan`: every whole record, including the whole messages of a
truncated chunk), appends a final ``rosbag2`` record describing what was kept, and writes
metadata.yaml (version 9) from all the files, so the bag reads everywhere again.
"""

from __future__ import annotations

import os
import pathlib
import re
from typing import Dict, List, Tuple

from .mcap_io import check_magic, McapError, McapFileWriter, read_summary, scan, ScanResult
from .metadata import (BagMetadata, FileInfo, INT64_MAX, MetadataError, parse_metadata, parse_qos,
                       serialized_metadata, summarize, TopicInfo)
from .storage import (BagError, fsync_dir, METADATA_FILE, metadata_from_file, ros_distro,
                      write_metadata_file)

_SPLIT_INDEX = re.compile(r'.+_(\d+)\.mcap$')


def _writer_metadata(name: str, w: McapFileWriter, distro: str) -> BagMetadata:
    """The metadata of one rebuilt file, from what its writer holds."""
    topics = []
    for cid, ch in sorted(w.channels.items()):
        schema = w.schemas.get(ch.schema_id)
        try:
            qos = parse_qos(ch.metadata.get('offered_qos_profiles', ''))
        except MetadataError:
            qos = []
        topics.append(TopicInfo(ch.topic, schema.name if schema else '', ch.message_encoding,
                                qos, ch.metadata.get('topic_type_hash', ''),
                                w.channel_counts.get(cid, 0)))
    n = w.message_count
    f = FileInfo(name, w.start_time if n else INT64_MAX, w.end_time - w.start_time if n else 0,
                 n)
    return summarize(BagMetadata(topics=topics, files=[f], ros_distro=distro))


def _rebuild(path: pathlib.Path, backup: bool) -> Tuple[int, bool]:
    """Rewrite a file lacking its summary from a scan; (messages kept, partial chunk used)."""
    res = ScanResult()
    tmp = path.with_name(path.name + '.recovering')
    if tmp.exists():
        tmp.unlink()
    out = McapFileWriter(str(tmp), fsync=False)
    ids: Dict[int, int] = {}
    schema_ids: Dict[int, int] = {}
    copied = 0
    try:
        for msg in scan(str(path), res):
            for m in res.metadata[copied:]:
                out.add_metadata(m.name, m.metadata)
            copied = len(res.metadata)
            cid = ids.get(msg.channel_id)
            if cid is None:
                ch = res.channels[msg.channel_id]
                sid = 0
                if ch.schema_id:
                    sid = schema_ids.get(ch.schema_id)
                    if sid is None:
                        sc = res.schemas[ch.schema_id]
                        sid = schema_ids[ch.schema_id] = out.add_schema(sc.name, sc.encoding,
                                                                        sc.data)
                cid = ids[msg.channel_id] = out.add_channel(ch.topic, sid, ch.message_encoding,
                                                            ch.metadata)
            out.write(cid, msg.log_time, msg.data, msg.publish_time)
        for m in res.metadata[copied:]:
            out.add_metadata(m.name, m.metadata)
        distro = ''
        for m in res.metadata:
            if m.name == 'rosbag2' and 'serialized_metadata' in m.metadata:
                try:
                    distro = parse_metadata(m.metadata['serialized_metadata']).ros_distro
                except MetadataError:
                    pass
        md = _writer_metadata(path.name, out, distro or ros_distro())
        out.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata(md)})
        out.fsync = True
        out.finish()
    except BaseException:
        out.abandon()
        tmp.unlink()
        raise
    if backup:
        os.replace(path, path.with_name(path.name + '.orig'))
    os.replace(tmp, path)
    fsync_dir(path.parent)
    return out.message_count, res.salvaged_partial_chunk


def recover(path: str, backup: bool = True) -> List[str]:
    """Rebuild a bag after a crash; returns one line per action taken.

    A directory: each ``<base>_<N>.mcap`` without a summary is rewritten from what is on disk
    (original kept as ``.orig`` with ``backup``), then metadata.yaml is regenerated from all
    files. A bare file: rewritten in place when it lacks its summary.
    """
    p = pathlib.Path(path)
    notes: List[str] = []
    if p.is_dir():
        files = sorted((f for f in p.glob('*.mcap') if f.is_file()),
                       key=lambda f: (int(_SPLIT_INDEX.match(f.name).group(1))
                                      if _SPLIT_INDEX.match(f.name) else -1, f.name))
        if not files:
            raise BagError(f'{p}: no .mcap files to recover')
    elif p.is_file():
        files = [p]
    else:
        raise BagError(f'{p}: no such file or directory')
    for f in files:
        try:
            check_magic(str(f))
            complete = read_summary(str(f)).complete
        except McapError as exc:
            raise BagError(str(exc)) from None
        if complete:
            notes.append(f'{f.name}: complete')
            continue
        n, partial = _rebuild(f, backup)
        extra = ' (incl. whole messages of a truncated chunk)' if partial else ''
        notes.append(f'{f.name}: rebuilt with {n} messages{extra}')
    if p.is_dir():
        merged = BagMetadata(ros_distro='', files=[])
        topics: Dict[str, TopicInfo] = {}
        for f in files:
            md, _ = metadata_from_file(str(f))
            merged.version = 9
            merged.ros_distro = merged.ros_distro or md.ros_distro
            merged.files += md.files
            for t in md.topics:
                if t.name in topics:
                    topics[t.name].message_count += t.message_count
                else:
                    topics[t.name] = t
        merged.topics = list(topics.values())
        summarize(merged)
        write_metadata_file(p, merged)
        notes.append(f'{METADATA_FILE}: written ({merged.message_count} messages, '
                     f'{len(merged.topics)} topics, {len(files)} files)')
    return notes
