"""metadata.yaml versus the data files of a bag directory: the files are the truth.

rosbag2 reads a directory through its metadata.yaml (``docs/bags.md``), but the file can
disagree with the ``.mcap`` files it lists (edited by hand, copied from another run, a file
rewritten or re-indexed). :func:`compare` checks it against what each file holds, taken from
the file's summary (Statistics and Channels; a scan only for a file without one):

* ``message_count``, ``starting_time`` and ``duration`` against all the files (start =
  min(log_time), duration = max - min);
* every ``topics_with_message_count`` entry: listed but in no file, in a file but not listed,
  another type, another message count;
* every ``files[]`` entry (metadata version >= 5): message count, start and duration.

It returns the effective metadata (counts, times, topics and types as the files hold them;
QoS, type hashes, version, distro and custom data as metadata.yaml says) and one
:class:`Mismatch` per disagreement. A listed topic with no message is invisible to a scan, so
it only counts as absent when every file has its summary.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Dict, List, NamedTuple, Sequence, Tuple

from .metadata import BagMetadata, FileInfo, summarize, TopicInfo


class Mismatch(NamedTuple):
    """One field of metadata.yaml that disagrees with the data file(s); ``str()`` says how."""

    field: str      # e.g. 'topics_with_message_count[/joint_states].message_count'
    file: str       # the data file(s) compared with, e.g. 'b_0.mcap'
    listed: Any     # what metadata.yaml says (None: not listed)
    found: Any      # what the file(s) hold (None: not there)
    text: str

    def __str__(self) -> str:
        return self.text


def files_listed(doc: Any) -> bool:
    """True when a metadata.yaml document has a ``files`` list (version >= 5) to check."""
    if isinstance(doc, dict) and 'rosbag2_bagfile_information' in doc:
        doc = doc['rosbag2_bagfile_information']
    return isinstance(doc, dict) and bool(doc.get('files'))


def _secs(ns: int) -> str:
    sign = '-' if ns < 0 else ''
    sec, nsec = divmod(abs(int(ns)), 1_000_000_000)
    return f'{sign}{sec}.{nsec:09d} s'


def _label(names: Sequence[str]) -> str:
    if len(names) <= 3:
        return ' + '.join(names) or 'no file'
    return f'{names[0]} .. {names[-1]} ({len(names)} files)'


def _merge_topics(found: Sequence[Tuple[BagMetadata, bool]]) -> Dict[str, TopicInfo]:
    """The topics of all the files, counts summed (first file's type and QoS)."""
    out: Dict[str, TopicInfo] = {}
    for fmd, _ in found:
        for t in fmd.topics:
            if t.name in out:
                out[t.name].message_count += t.message_count
            else:
                out[t.name] = replace(t, offered_qos_profiles=list(t.offered_qos_profiles))
    return out


class _Report:
    def __init__(self, where: str) -> None:
        self.where = where
        self.items: List[Mismatch] = []

    def add(self, field: str, file: str, listed: Any, found: Any, text: str) -> None:
        self.items.append(Mismatch(field, file, listed, found, f'{self.where}: {field}: {text}'))

    def times(self, prefix: str, file: str, listed: FileInfo, found: FileInfo) -> None:
        """starting_time / duration of the bag (or of one file) against its messages."""
        if listed.starting_time != found.starting_time:
            self.add(f'{prefix}starting_time', file, listed.starting_time, found.starting_time,
                     f'says {listed.starting_time} ns, {file} starts at {found.starting_time} ns '
                     f'(off by {_secs(listed.starting_time - found.starting_time)})')
        if listed.duration != found.duration:
            self.add(f'{prefix}duration', file, listed.duration, found.duration,
                     f'says {_secs(listed.duration)}, {file} spans {_secs(found.duration)}')

    def count(self, field: str, file: str, listed: int, found: int, what: str) -> None:
        if listed != found:
            self.add(field, file, listed, found, f'says {listed} messages{what}, {file} has '
                     f'{found}')


def compare(listed: BagMetadata, found: Sequence[Tuple[BagMetadata, bool]],
            where: str = 'metadata.yaml', per_file: bool = True
            ) -> Tuple[BagMetadata, List[Mismatch]]:
    """(effective metadata, mismatches) of ``listed`` against its files.

    ``found``: for each of ``listed.files``, in order, what :func:`.storage.metadata_from_file`
    says of it ((metadata, has a summary)). ``where`` names metadata.yaml in the messages;
    ``per_file=False`` skips the ``files[]`` checks (metadata without a ``files`` list).
    """
    report = _Report(where)
    names = [fmd.files[0].path for fmd, _ in found]
    label = _label(names)
    files: List[FileInfo] = []
    file_report = _Report(where)
    for lf, (fmd, _) in zip(listed.files, found):
        ff = fmd.files[0]
        files.append(FileInfo(lf.path, ff.starting_time, ff.duration, ff.message_count))
        if per_file:
            key = f'files[{lf.path}].'
            file_report.count(key + 'message_count', ff.path, lf.message_count,
                              ff.message_count, '')
            if ff.message_count:
                file_report.times(key, ff.path, lf, ff)
    in_files = _merge_topics(found)
    all_summarized = all(complete for _, complete in found)
    topic_report = _Report(where)
    topics: List[TopicInfo] = []
    for t in listed.topics:
        key = f'topics_with_message_count[{t.name}]'
        f = in_files.get(t.name)
        if f is None:
            if all_summarized or t.message_count:
                topic_report.add(key, label, t.type, None,
                                 f'lists {t.name} ({t.type}, {t.message_count} messages), '
                                 f'{label} has no such topic')
            else:                    # a scan cannot see a channel that has no message
                topics.append(replace(t))
            continue
        if f.type and f.type != t.type:
            topic_report.add(key + '.topic_metadata.type', label, t.type, f.type,
                             f'says {t.name} is {t.type}, {label} has {f.type}')
        topic_report.count(key + '.message_count', label, t.message_count, f.message_count,
                           f' on {t.name}')
        topics.append(replace(t, type=f.type or t.type, message_count=f.message_count))
    listed_names = {t.name for t in listed.topics}
    for name, f in in_files.items():
        if name not in listed_names:
            topic_report.add(f'topics_with_message_count[{name}]', label, None, f.type,
                             f'does not list {name}, {label} has it ({f.type}, '
                             f'{f.message_count} messages)')
            topics.append(f)
    effective = summarize(replace(listed, topics=topics, files=files))
    report.count('message_count', label, listed.message_count, effective.message_count, '')
    if effective.message_count:
        whole = FileInfo('', effective.starting_time, effective.duration)
        report.times('', label, FileInfo('', listed.starting_time, listed.duration), whole)
    return effective, report.items + topic_report.items + file_report.items
