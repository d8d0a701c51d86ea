"""rosbag2 bag metadata and QoS serialization, as Jazzy writes and reads them (pure, no ROS).

``docs/bags.md``:

* "QoS profiles": one profile per discovered publisher; v9 writes string enums and ``{sec, nsec}``
  durations, as a YAML *string* in the Channel metadata ``offered_qos_profiles`` and as a YAML
  *sequence* in metadata.yaml and ``serialized_metadata``. :func:`qos_yaml` reproduces the exact
  channel string; :func:`parse_qos` reads every older form (int enums, QoS as a string, Foxy
  "infinite" durations).
* "metadata.yaml" (version 9): every key present (the rosbag2 decoder throws on a missing one),
  ``custom_data: ~`` when empty, QoS as a sequence. :func:`serialized_metadata` is rosbag2's
  ``YAML::Dump`` of ``BagMetadata`` (the ``rosbag2`` Metadata record), :func:`metadata_yaml`
  the same under ``rosbag2_bagfile_information:``; both come from one :class:`BagMetadata`
  so rosbags' connection matching (a topic whose two QoS lists differ is dropped) never drops
  messages.
* "Recording" / "Playback": :func:`adapt_request_to_offers` (recorder) and
  :func:`adapt_offer_to_recorded_offers` (player) are rosbag2's QoS adaptation rules.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from typing import Any, Dict, List, Optional, Sequence

INT64_MAX = 2 ** 63 - 1
INFINITE = {'sec': 9223372036, 'nsec': 854775807}
#: Foxy-era spellings of an infinite duration (read, never written).
_FOXY_INFINITE = ((2147483647, 4294967295), (2147483647, 2147483647))

HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic', 'unknown',
              'best_available')
_ENUMS = {'history': HISTORY, 'reliability': RELIABILITY, 'durability': DURABILITY,
          'liveliness': LIVELINESS}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
QOS_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
            'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')

QosDict = Dict[str, Any]


class MetadataError(ValueError):
    """metadata.yaml or a ``rosbag2`` record could not be understood; the message says why."""


# ---------------------------------------------------------------------------------- QoS
def duration_dict(ns: int) -> Dict[str, int]:
    """Nanoseconds -> rosbag2's ``{sec, nsec}`` (INT64_MAX -> RMW_DURATION_INFINITE)."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def duration_ns(d: Dict[str, int]) -> int:
    """``{sec, nsec}`` -> nanoseconds; every infinite spelling -> INT64_MAX."""
    sec, nsec = int(d.get('sec', 0)), int(d.get('nsec', 0))
    if (sec, nsec) in _FOXY_INFINITE or (sec, nsec) == (INFINITE['sec'], INFINITE['nsec']):
        return INT64_MAX
    return min(sec * 1_000_000_000 + nsec, INT64_MAX)


def qos_dict(history: str = 'unknown', depth: int = 0, reliability: str = 'reliable',
             durability: str = 'volatile', deadline_ns: int = INT64_MAX,
             lifespan_ns: int = INT64_MAX, liveliness: str = 'automatic',
             lease_ns: int = INT64_MAX, avoid_ros_namespace_conventions: bool = False
             ) -> QosDict:
    """One offered profile as rosbag2 v9 stores it (defaults: a Fast DDS offer via discovery)."""
    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': duration_dict(deadline_ns),
            'lifespan': duration_dict(lifespan_ns), 'liveliness': liveliness,
            'liveliness_lease_duration': duration_dict(lease_ns),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


def _enum(key: str, value: Any) -> str:
    names = _ENUMS[key]
    if isinstance(value, bool):
        raise MetadataError(f'QoS {key}: {value!r} is not a policy')
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise MetadataError(f'QoS {key}: unknown value {value}')
        return names[value]
    text = str(value).strip().lower()
    if text not in names:
        raise MetadataError(f'QoS {key}: unknown value {value!r}')
    return text


def normalize_qos(profile: Dict[str, Any]) -> QosDict:
    """One profile of any version -> the v9 form (string enums, canonical infinite)."""
    if not isinstance(profile, dict):
        raise MetadataError(f'QoS profile must be a mapping, got {profile!r}')
    out: QosDict = {}
    for key in QOS_KEYS:
        value = profile.get(key)
        if key in _ENUMS:
            out[key] = _enum(key, 'system_default' if value is None else value)
        elif key in _DURATIONS:
            out[key] = duration_dict(duration_ns(value or {}))
        elif key == 'depth':
            out[key] = int(value or 0)
        else:
            out[key] = bool(value)
    return out


def parse_qos(value: Any) -> List[QosDict]:
    """``offered_qos_profiles`` as found (YAML string of any version, or a sequence) -> v9."""
    if value is None or value == '':
        return []
    if isinstance(value, str):
        import yaml
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise MetadataError(f'offered_qos_profiles is not YAML: {exc}'.splitlines()[0])
        if value is None:
            return []
    if not isinstance(value, list):
        raise MetadataError(f'offered_qos_profiles must be a sequence, got {value!r}')
    return [normalize_qos(p) for p in value]


def _qos_lines(profiles: Sequence[QosDict], indent: int) -> List[str]:
    pad = ' ' * indent
    lines = []
    for p in profiles:
        first = True
        for key in QOS_KEYS:
            lead = pad + ('- ' if first else '  ')
            first = False
            v = p[key]
            if key in _DURATIONS:
                lines += [f'{lead}{key}:', f'{pad}    sec: {v["sec"]}',
                          f'{pad}    nsec: {v["nsec"]}']
            elif isinstance(v, bool):
                lines.append(f'{lead}{key}: {"true" if v else "false"}')
            else:
                lines.append(f'{lead}{key}: {v}')
    return lines


def qos_yaml(profiles: Sequence[QosDict]) -> str:
    """The Channel metadata QoS string, byte for byte (``[]`` when empty, no final newline)."""
    if not profiles:
        return '[]'
    return '\n'.join(_qos_lines(profiles, 0))


def adapt_request_to_offers(offers: Sequence[QosDict]) -> Dict[str, str]:
    """rosbag2's subscription policies: reliable / transient_local only if every offer is."""
    if not offers:
        return {'reliability': 'reliable', 'durability': 'volatile'}
    reliable = all(o['reliability'] == 'reliable' for o in offers)
    latched = all(o['durability'] == 'transient_local' for o in offers)
    return {'reliability': 'reliable' if reliable else 'best_effort',
            'durability': 'transient_local' if latched else 'volatile'}


def adapt_offer_to_recorded_offers(offers: Sequence[QosDict]) -> QosDict:
    """rosbag2's player profile: the recorded offer when all agree, with keep_last(10).

    Otherwise (or with no offers) the default keep_last(10) / reliable / volatile.
    """
    default = qos_dict('keep_last', 10)
    if not offers:
        return default
    keys = ('reliability', 'durability', 'deadline', 'liveliness', 'liveliness_lease_duration')
    first = offers[0]
    if any(any(o[k] != first[k] for k in keys) for o in offers[1:]):
        return default
    out = dict(first)
    out['history'], out['depth'] = 'keep_last', 10
    for key in ('reliability', 'durability', 'liveliness'):
        if out[key] in ('unknown', 'best_available'):
            out[key] = default[key]
    return out


# ---------------------------------------------------------------------------------- metadata
@dataclass
class TopicInfo:
    """One ``topics_with_message_count`` entry."""

    name: str
    type: str
    serialization_format: str = 'cdr'
    offered_qos_profiles: List[QosDict] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0


@dataclass
class FileInfo:
    """One ``files`` entry: per-file start, duration and count."""

    path: str
    starting_time: int = INT64_MAX
    duration: int = 0
    message_count: int = 0


@dataclass
class BagMetadata:
    """rosbag2's ``BagMetadata`` (metadata.yaml); times in ns since the epoch (or sim time)."""

    version: int = 9
    storage_identifier: str = 'mcap'
    starting_time: int = INT64_MAX
    duration: int = 0
    message_count: int = 0
    topics: List[TopicInfo] = field(default_factory=list)
    compression_format: str = ''
    compression_mode: str = ''
    files: List[FileInfo] = field(default_factory=list)
    custom_data: Dict[str, str] = field(default_factory=dict)
    ros_distro: str = ''

    @property
    def relative_file_paths(self) -> List[str]:
        return [f.path for f in self.files]


def _scalar(value: Any) -> str:
    """A YAML scalar as yaml-cpp writes it: plain when safe, ``""`` when empty, else quoted."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text == '':
        return '""'
    import yaml
    try:
        plain = yaml.safe_load(text) == text and '\n' not in text and ': ' not in text
    except yaml.YAMLError:
        plain = False
    if plain and not text.startswith(('-', '?', '!', '&', '*', '#', '|', '>', '%', '@', '`')):
        return text
    return json.dumps(text)


def _seq(lines: List[str], key: str, items: List[List[str]], indent: int) -> None:
    pad = ' ' * indent
    if not items:
        lines += [f'{pad}{key}:', f'{pad}  []']
        return
    lines.append(f'{pad}{key}:')
    for item in items:
        lines.append(f'{pad}  - {item[0]}')
        lines += [f'{pad}    {rest}' for rest in item[1:]]


def serialized_metadata(md: BagMetadata) -> str:
    """``YAML::Dump(BagMetadata)`` without the wrapper: the ``rosbag2`` record value."""
    lines = [f'version: {md.version}', f'storage_identifier: {_scalar(md.storage_identifier)}',
             'duration:', f'  nanoseconds: {md.duration}', 'starting_time:',
             f'  nanoseconds_since_epoch: {md.starting_time}',
             f'message_count: {md.message_count}']
    topics = []
    for t in md.topics:
        item = ['topic_metadata:', f'  name: {_scalar(t.name)}', f'  type: {_scalar(t.type)}',
                f'  serialization_format: {_scalar(t.serialization_format)}']
        if t.offered_qos_profiles:
            item.append('  offered_qos_profiles:')
            item += _qos_lines(t.offered_qos_profiles, 4)
        else:
            item += ['  offered_qos_profiles:', '    []']
        item += [f'  type_description_hash: {_scalar(t.type_description_hash)}',
                 f'message_count: {t.message_count}']
        topics.append(item)
    _seq(lines, 'topics_with_message_count', topics, 0)
    lines += [f'compression_format: {_scalar(md.compression_format)}',
              f'compression_mode: {_scalar(md.compression_mode)}']
    _seq(lines, 'relative_file_paths', [[_scalar(p)] for p in md.relative_file_paths], 0)
    files = [[f'path: {_scalar(f.path)}', 'starting_time:',
              f'  nanoseconds_since_epoch: {f.starting_time}', 'duration:',
              f'  nanoseconds: {f.duration}', f'message_count: {f.message_count}']
             for f in md.files]
    _seq(lines, 'files', files, 0)
    if md.custom_data:
        lines.append('custom_data:')
        lines += [f'  {_scalar(k)}: {_scalar(v)}' for k, v in md.custom_data.items()]
    else:
        lines.append('custom_data: ~')
    lines.append(f'ros_distro: {_scalar(md.ros_distro)}')
    return '\n'.join(lines)


def metadata_yaml(md: BagMetadata) -> str:
    """metadata.yaml content (rosbag2 writes no final newline)."""
    body = serialized_metadata(md).split('\n')
    return 'rosbag2_bagfile_information:\n' + '\n'.join('  ' + line for line in body)


def _get(d: Dict[str, Any], *keys: str, default: Any = None) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def parse_metadata(doc: Any, where: str = 'metadata') -> BagMetadata:
    """metadata.yaml (with or without the wrapper) or a ``serialized_metadata`` -> BagMetadata.

    Accepts versions 1-9 (QoS as a string or a sequence, int or string enums); raises
    :class:`MetadataError` naming ``where`` when a required key is missing or malformed.
    """
    if isinstance(doc, (str, bytes)):
        import yaml
        try:
            doc = yaml.safe_load(doc)
        except yaml.YAMLError as exc:
            raise MetadataError(f'{where}: not YAML ({str(exc).splitlines()[0]})') from None
    if isinstance(doc, dict) and 'rosbag2_bagfile_information' in doc:
        doc = doc['rosbag2_bagfile_information']
    if not isinstance(doc, dict) or 'version' not in doc:
        raise MetadataError(f'{where}: no rosbag2_bagfile_information with a version')
    try:
        topics = []
        for entry in doc.get('topics_with_message_count') or []:
            tm = entry['topic_metadata']
            topics.append(TopicInfo(
                name=str(tm['name']), type=str(tm['type']),
                serialization_format=str(tm.get('serialization_format') or 'cdr'),
                offered_qos_profiles=parse_qos(tm.get('offered_qos_profiles')),
                type_description_hash=str(tm.get('type_description_hash') or ''),
                message_count=int(entry.get('message_count') or 0)))
        files = [FileInfo(path=str(f['path']),
                          starting_time=int(_get(f, 'starting_time', 'nanoseconds_since_epoch',
                                                 default=INT64_MAX)),
                          duration=int(_get(f, 'duration', 'nanoseconds', default=0)),
                          message_count=int(f.get('message_count') or 0))
                 for f in doc.get('files') or []]
        if not files:
            files = [FileInfo(path=str(p)) for p in doc.get('relative_file_paths') or []]
        return BagMetadata(
            version=int(doc['version']),
            storage_identifier=str(doc.get('storage_identifier') or ''),
            starting_time=int(_get(doc, 'starting_time', 'nanoseconds_since_epoch',
                                   default=INT64_MAX)),
            duration=int(_get(doc, 'duration', 'nanoseconds', default=0)),
            message_count=int(doc.get('message_count') or 0), topics=topics,
            compression_format=str(doc.get('compression_format') or ''),
            compression_mode=str(doc.get('compression_mode') or ''), files=files,
            custom_data={str(k): str(v) for k, v in (doc.get('custom_data') or {}).items()},
            ros_distro=str(doc.get('ros_distro') or ''))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, MetadataError):
            raise MetadataError(f'{where}: {exc}') from None
        raise MetadataError(f'{where}: malformed ({type(exc).__name__}: {exc})') from None


def check_v9(doc: Any) -> List[str]:
    """What rosbag2 Jazzy's strict decoder would throw on; empty when it would accept ``doc``."""
    if isinstance(doc, dict) and 'rosbag2_bagfile_information' in doc:
        doc = doc['rosbag2_bagfile_information']
    problems = []
    top = {'version': int, 'storage_identifier': str, 'message_count': int,
           'topics_with_message_count': list, 'relative_file_paths': list,
           'compression_format': str, 'compression_mode': str, 'files': list,
           'ros_distro': str}
    for key, kind in top.items():
        if not isinstance(_get(doc, key), kind):
            problems.append(f'{key} missing or not {kind.__name__}')
    if 'custom_data' not in (doc or {}):
        problems.append('custom_data missing')
    for path in (('duration', 'nanoseconds'), ('starting_time', 'nanoseconds_since_epoch')):
        if not isinstance(_get(doc, *path), int):
            problems.append('.'.join(path) + ' missing')
    for entry in _get(doc, 'topics_with_message_count', default=[]) or []:
        tm = _get(entry, 'topic_metadata', default={})
        for key in ('name', 'type', 'serialization_format', 'type_description_hash'):
            if not isinstance(_get(tm, key), str):
                problems.append(f'topic {key} missing')
        if not isinstance(_get(tm, 'offered_qos_profiles'), list):
            problems.append('offered_qos_profiles is not a sequence')
    for f in _get(doc, 'files', default=[]) or []:
        for path in (('path',), ('starting_time', 'nanoseconds_since_epoch'),
                     ('duration', 'nanoseconds'), ('message_count',)):
            if _get(f, *path) is None:
                problems.append('files[].' + '.'.join(path) + ' missing')
    return problems


def summarize(md: BagMetadata, files: Optional[List[FileInfo]] = None) -> BagMetadata:
    """Recompute the bag-level start, duration and count from ``files`` (or ``md.files``)."""
    files = md.files if files is None else files
    md.files = files
    used = [f for f in files if f.message_count > 0]
    md.message_count = sum(f.message_count for f in files)
    if used:
        md.starting_time = min(f.starting_time for f in used)
        end = max(f.starting_time + f.duration for f in used)
        md.duration = end - md.starting_time
    else:
        md.starting_time, md.duration = INT64_MAX, 0
    return md
