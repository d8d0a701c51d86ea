"""rosbag2 bag directories: write (with splitting) and open (a directory or a bare file).

``docs/bags.md``:

* "Files": ``<uri>/<basename(uri)>_<N>.mcap`` + ``metadata.yaml``; an existing directory is
  refused ("Bag directory already exists"). After a split each file gets its own Header, both
  ``rosbag2`` records and every topic re-created.
* "Records in an MCAP file": the ``rosbag2`` metadata records are written at open (initial
  state, INT64_MAX start, no topics) and at close (final state); metadata.yaml (version 9) is
  written at close, from the same :class:`~.metadata.BagMetadata` as the records and channel
  QoS (so the two QoS lists always parse equal).
* "Reading": a directory is read through its metadata.yaml (file list, topics, QoS); a directory
  without one is not a bag. A bare ``.mcap`` is described from its summary (or a scan), the
  last ``rosbag2`` record (version, distro; none = version 8) and the Channels.
* metadata.yaml against its files (:mod:`.consistency`): the files are the truth; every
  disagreement (counts, topics, types, times) is in ``Bag.mismatches``, a listed file that is
  missing or not MCAP is a :class:`BagError`.
* "Crash safety and recovery": :func:`.recover.recover` rebuilds a bag after a crash.
"""

from __future__ import annotations

import os
import pathlib
from typing import Dict, Iterator, List, NamedTuple, Optional, Sequence, Tuple

from . import msgdefs
from .consistency import compare, files_listed, Mismatch
from .mcap_io import (check_magic, DEFAULT_PRESET, FileSummary, FLUSH_PERIOD, iter_messages,
                      McapError, McapFileWriter, read_summary, writer_options)
from .metadata import (BagMetadata, FileInfo, INT64_MAX, metadata_yaml, MetadataError,
                       parse_metadata, parse_qos, qos_yaml, serialized_metadata, summarize,
                       TopicInfo)

METADATA_FILE = 'metadata.yaml'
#: rosbag2's smallest accepted --max-bag-size [bytes].
MIN_SPLIT_SIZE = 86016


class BagError(ValueError):
    """Not a bag / not readable; ``str()`` is one line naming the file and the reason."""


def ros_distro() -> str:
    """``$ROS_DISTRO``, else ``jazzy`` (the distro of the wheels this package runs on)."""
    return os.environ.get('ROS_DISTRO') or 'jazzy'


def fsync_dir(path: pathlib.Path) -> None:
    """fsync a directory so a rename in it survives a power cut (best effort)."""
    try:
        fd = os.open(str(path), os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_metadata_file(directory: pathlib.Path, md: BagMetadata) -> pathlib.Path:
    """Write ``metadata.yaml`` atomically (temp file, fsync, rename)."""
    path = directory / METADATA_FILE
    tmp = directory / (METADATA_FILE + '.tmp')
    with open(tmp, 'w', encoding='utf-8') as f:
        f.write(metadata_yaml(md))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(directory)
    return path


class BagWriter:
    """A bag directory being recorded: topics, messages, splits, final metadata.

    ``max_bagfile_size`` [bytes] and ``max_bagfile_duration`` [ns] (0 = no limit) split like
    rosbag2: checked before each message; the new file re-creates every topic. ``preset``:
    rosbag2's storage preset (:data:`.mcap_io.PRESETS`); ``chunk_size`` (None = the preset's).
    """

    def __init__(self, uri: str, max_bagfile_size: int = 0, max_bagfile_duration: int = 0,
                 chunk_size: Optional[int] = None, flush_period: float = FLUSH_PERIOD,
                 fsync: bool = True, distro: Optional[str] = None,
                 preset: str = DEFAULT_PRESET) -> None:
        writer_options(preset, chunk_size)         # an unknown preset: ValueError first
        self.dir = pathlib.Path(uri)
        if self.dir.exists():
            raise FileExistsError(f'Bag directory already exists ({self.dir}), can not '
                                  'record to it')
        self.dir.mkdir(parents=True)
        self.base = self.dir.resolve().name
        self.max_size = int(max_bagfile_size)
        self.max_duration = int(max_bagfile_duration)
        self._opts = dict(chunk_size=chunk_size, flush_period=flush_period, fsync=fsync,
                          preset=preset)
        self.metadata = BagMetadata(ros_distro=distro if distro is not None else ros_distro())
        self.topics: List[TopicInfo] = []
        self._topic_ids: Dict[str, int] = {}
        self._schema_of: Dict[str, Tuple[str, bytes]] = {}
        self.file: Optional[FileInfo] = None
        self.writer: Optional[McapFileWriter] = None
        self._channels: List[int] = []
        self.closed = False
        self._open_file()

    # ------------------------------------------------------------------ files
    def _snapshot(self) -> BagMetadata:
        self._sync_file()
        md = self.metadata
        md.topics = self.topics
        return summarize(md)

    def _open_file(self) -> None:
        name = f'{self.base}_{len(self.metadata.files)}.mcap'
        self.file = FileInfo(path=name)
        first = not self.metadata.files
        self.metadata.files.append(self.file)
        self.writer = McapFileWriter(str(self.dir / name), **self._opts)
        md = self._snapshot()
        if first:
            md = BagMetadata(ros_distro=md.ros_distro, files=[FileInfo(path=name)])
        self.writer.add_metadata('rosbag2', {'serialized_metadata': serialized_metadata(md)})
        self._schemas: Dict[str, int] = {}
        self._channels = [self._register(t) for t in self.topics]

    def _sync_file(self) -> None:
        """The open file's ``files`` entry from its writer, which keeps the count and the
        start / end times (one place for that bookkeeping)."""
        w, f = self.writer, self.file
        if w.message_count:
            f.starting_time, f.duration = w.start_time, w.end_time - w.start_time
            f.message_count = w.message_count

    def _register(self, t: TopicInfo) -> int:
        sid = self._schemas.get(t.type)
        if sid is None:
            encoding, data = self._schema_of[t.type]
            sid = self._schemas[t.type] = self.writer.add_schema(t.type, encoding, data)
        meta = {'offered_qos_profiles': qos_yaml(t.offered_qos_profiles),
                'topic_type_hash': t.type_description_hash}
        return self.writer.add_channel(t.name, sid, t.serialization_format, meta)

    def _close_file(self) -> None:
        self.writer.add_metadata('rosbag2',
                                 {'serialized_metadata': serialized_metadata(self._snapshot())})
        self.writer.finish()

    def split(self) -> None:
        """Finish the current file and continue in ``<base>_<N+1>.mcap``."""
        self._close_file()
        self._open_file()

    # ------------------------------------------------------------------ topics and data
    def create_topic(self, name: str, type_name: str, serialization_format: str = 'cdr',
                     offered_qos_profiles: Sequence[dict] = (), type_hash: str = '') -> int:
        """Add a topic (listed in metadata even with 0 messages); returns its id for write()."""
        if name in self._topic_ids:
            return self._topic_ids[name]
        if type_name not in self._schema_of:
            self._schema_of[type_name] = msgdefs.definition(type_name)
        t = TopicInfo(name=name, type=type_name, serialization_format=serialization_format,
                      offered_qos_profiles=list(offered_qos_profiles),
                      type_description_hash=type_hash or msgdefs.type_hash(type_name))
        self.topics.append(t)
        self._topic_ids[name] = len(self.topics) - 1
        self._channels.append(self._register(t))
        return len(self.topics) - 1

    def write(self, topic_id: int, log_time: int, data: bytes,
              publish_time: Optional[int] = None) -> None:
        """Record one serialized message received at ``log_time`` [ns]."""
        w = self.writer
        if w.message_count and (
                (self.max_duration and log_time - w.start_time > self.max_duration)
                or (self.max_size and w.size >= self.max_size)):
            self.split()
        self.writer.write(self._channels[topic_id], log_time, data, publish_time)
        self.topics[topic_id].message_count += 1

    def tick(self) -> bool:
        """Apply the time-based flush policy (call every ``flush_period / 4``)."""
        return self.writer.tick()

    def close(self) -> BagMetadata:
        """Finish the last file and write metadata.yaml; returns the final metadata."""
        if not self.closed:
            self.closed = True
            self._close_file()
            write_metadata_file(self.dir, self._snapshot())
        return self.metadata


# ====================================================================================== reading
def _load_yaml(text: str) -> object:
    """metadata.yaml as a document; bad YAML stays text, for parse_metadata to name the error."""
    import yaml
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


class BagMessage(NamedTuple):
    """One stored message: the raw bytes exactly as recorded."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes


def metadata_from_file(path: str, summary: Optional[FileSummary] = None
                       ) -> Tuple[BagMetadata, bool]:
    """Describe a bare ``.mcap`` as rosbag2's ``MCAPStorage::get_metadata``; (md, complete)."""
    s = read_summary(path) if summary is None else summary
    md = BagMetadata(version=8, ros_distro='')
    record = s.rosbag2_record()
    if record is not None:
        try:
            rec = parse_metadata(record, where=f'{path} rosbag2 record')
            md.version, md.ros_distro = rec.version, rec.ros_distro
            md.custom_data = rec.custom_data
        except MetadataError:
            pass
    counts = s.statistics.channel_message_counts if s.statistics else {}
    for cid in sorted(s.channels):
        ch = s.channels[cid]
        schema = s.schemas.get(ch.schema_id)
        if schema is None:
            continue
        try:
            qos = parse_qos(ch.metadata.get('offered_qos_profiles', ''))
        except MetadataError:
            qos = []
        md.topics.append(TopicInfo(name=ch.topic, type=schema.name,
                                   serialization_format=ch.message_encoding,
                                   offered_qos_profiles=qos,
                                   type_description_hash=ch.metadata.get('topic_type_hash', ''),
                                   message_count=counts.get(cid, 0)))
    st = s.statistics
    n = st.message_count if st else 0
    f = FileInfo(path=os.path.basename(path), message_count=n,
                 starting_time=st.message_start_time if n else INT64_MAX,
                 duration=(st.message_end_time - st.message_start_time) if n else 0)
    md.files = [f]
    return summarize(md), s.complete


class Bag:
    """A bag opened for reading: a directory with metadata.yaml or a bare ``.mcap`` file.

    ``metadata`` is what the files hold (a directory: metadata.yaml corrected from the files'
    summaries, see :mod:`.consistency`); ``listed_metadata`` is metadata.yaml as written (None
    for a bare file) and ``mismatches`` every way it disagrees with the files (one line each).
    """

    def __init__(self, path: str) -> None:
        p = pathlib.Path(path)
        self.path = p
        self.complete = True
        self.listed_metadata: Optional[BagMetadata] = None
        self.mismatches: List[Mismatch] = []
        if p.is_dir():
            meta = p / METADATA_FILE
            if not meta.is_file():
                has = sorted(p.glob('*.mcap'))
                hint = (f'; it holds {has[0].name}: run `bag recover {p}` or play the file'
                        if has else '')
                raise BagError(f'{p}: not a bag directory (no {METADATA_FILE}{hint})')
            try:
                doc = _load_yaml(meta.read_text(encoding='utf-8'))
                self.metadata = parse_metadata(doc, str(meta))
            except UnicodeDecodeError as exc:
                raise BagError(f'{meta}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at '
                               f'offset {exc.start}); is it a metadata.yaml?') from None
            except (MetadataError, OSError) as exc:
                raise BagError(str(exc)) from None
            if self.metadata.storage_identifier not in ('mcap', ''):
                raise BagError(f'{meta}: storage {self.metadata.storage_identifier!r} is not '
                               'supported (only mcap)')
            self.files = [str(p / f) for f in self.metadata.relative_file_paths]
            for f in self.files:
                if not os.path.isfile(f):
                    raise BagError(f'{f}: listed in {meta} but missing')
                self._check(f)
            self.summaries = [self._summary(f) for f in self.files]
            self.listed_metadata = self.metadata
            found = [metadata_from_file(f, s) for f, s in zip(self.files, self.summaries)]
            self.metadata, self.mismatches = compare(self.metadata, found, str(meta),
                                                     files_listed(doc))
        elif p.is_file():
            self._check(str(p))
            self.files = [str(p)]
            self.summaries = [self._summary(str(p))]
            self.metadata, self.complete = metadata_from_file(str(p), self.summaries[0])
        else:
            raise BagError(f'{p}: no such file or directory')
        self.topics: Dict[str, TopicInfo] = {t.name: t for t in self.metadata.topics}

    def file_warnings(self) -> List[str]:
        """One line per file that is not whole (no summary: truncated or still being written),
        naming it; such a file is read as far as it is whole, in file order."""
        return [f'{f}: no summary (truncated?): reading what is whole; `bag recover` rebuilds '
                'the summary and index' for f, s in zip(self.files, self.summaries)
                if not s.complete]

    @staticmethod
    def _check(path: str) -> None:
        try:
            check_magic(path)
        except McapError as exc:
            raise BagError(str(exc)) from None

    @staticmethod
    def _summary(path: str) -> FileSummary:
        try:
            return read_summary(path)
        except McapError as exc:
            raise BagError(str(exc)) from None

    def messages(self, topics: Optional[Sequence[str]] = None,
                 start_time: Optional[int] = None) -> Iterator[BagMessage]:
        """Every message (of ``topics``), file by file, in log-time order within a file."""
        for path, summary in zip(self.files, self.summaries):
            for channel, schema, msg in iter_messages(path, topics, start_time, summary):
                info = self.topics.get(channel.topic)
                type_name = schema.name if schema is not None else (info.type if info else '')
                yield BagMessage(channel.topic, type_name, msg.log_time, msg.publish_time,
                                 msg.data)
