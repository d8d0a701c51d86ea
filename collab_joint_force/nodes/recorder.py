"""``recorder``: record topics, raw, into a rosbag2-Jazzy-layout MCAP bag directory.

``recorder [TOPIC ...] [-o DIR] [-a] [-d S] [-b B] [-s mcap] [--storage-preset-profile
none|fastwrite|zstd_fast|zstd_small] [--use-sim-time] [--ros-args ...]``: ``ros2 bag record``'s
flags (rosbag2 Jazzy) where they apply (:func:`interpret`; the former ``recorder DIR``,
``--max-duration`` and ``--max-size`` still work, with a deprecation line). Every
message is recorded as the serialized CDR bytes the subscription received (``raw=True``, no
re-serialization), ``log_time`` = receive time on the node clock (the wall clock, or /clock
with ``use_sim_time``: under sim time nothing is subscribed before the first /clock, as
rosbag2 does, so no message is stamped 0), ``publish_time`` = ``log_time`` (rclpy's
EventsExecutor does not hand raw callbacks the rmw message info).

Discovery: a graph-polling timer (``discovery_period``) subscribes to each wanted topic once a
publisher of it appears, so publishers that start after the recorder are recorded too. The
subscription QoS is adapted to the offers as rosbag2 does (reliable only if every offer is
reliable, transient_local only if every offer is), with a deep queue (``queue_depth``, default
1000: one second at 1 kHz) so a burst is never dropped; the *offered* profiles are what is
stored. The file format (``docs/bags.md``), the storage presets (``storage_preset_profile``,
rosbag2's names; default ``none``: uncompressed, as rosbag2), the bounded-loss flush policy
(chunks closed every ``flush_period`` = 1 s and fsync-ed, so SIGKILL loses at most that window
plus a tick) and splitting are :mod:`collab_joint_force.bag`. SIGINT / SIGTERM finalize a
complete bag in :meth:`close`. An existing bag directory is refused (exit code 2). The
parameters are :mod:`collab_joint_force.schemas.recorder`.
"""

from __future__ import annotations

import datetime
import os
import re
import sys
import time
from typing import Any, Dict, List, Optional, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from collab_joint_force.bag import msgdefs
from collab_joint_force.bag.mcap_io import DEFAULT_PRESET, PRESETS
from collab_joint_force.bag.metadata import adapt_request_to_offers, qos_dict
from collab_joint_force.bag.storage import BagWriter
from collab_joint_force.nodes.runtime import run
from collab_joint_force.params import ConfigError, NodeParameters
from collab_joint_force.schemas.recorder import SCHEMA, validate


def default_uri(now: Optional[datetime.datetime] = None) -> str:
    """rosbag2's default bag name ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return (now or datetime.datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def offered_profile(qos: Any) -> dict:
    """An endpoint's rclpy QoSProfile (from discovery) -> the stored v9 offer."""
    return qos_dict(qos.history.short_key, qos.depth, qos.reliability.short_key,
                    qos.durability.short_key, qos.deadline.nanoseconds,
                    qos.lifespan.nanoseconds, qos.liveliness.short_key,
                    qos.liveliness_lease_duration.nanoseconds,
                    qos.avoid_ros_namespace_conventions)


def request_profile(offers: List[dict], depth: int) -> QoSProfile:
    """The subscription QoS for these offers (rosbag2's rule, our queue depth)."""
    policy = adapt_request_to_offers(offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=(ReliabilityPolicy.RELIABLE if policy['reliability'] == 'reliable'
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if policy['durability'] == 'transient_local' else DurabilityPolicy.VOLATILE))


def is_hidden(topic: str) -> bool:
    """A hidden topic (a name token starting with '_'), left out by ``--all`` as in rosbag2."""
    return any(token.startswith('_') for token in topic.split('/'))


class RecorderNode(Node):
    """The recorder; ``node_kwargs`` go to rclpy's Node (context, parameter_overrides)."""

    def __init__(self, node_name: str = 'recorder', notes: Sequence[str] = (),
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        for note in notes:                       # the command line's deprecation lines
            self.get_logger().warning(note)
        self.writer: Optional[BagWriter] = None
        self.params = NodeParameters(self, SCHEMA, validate)
        cfg = self.params.values
        self.uri = cfg['uri'] or default_uri()
        from rclpy.expand_topic_name import expand_topic_name
        self.wanted = {expand_topic_name(t, self.get_name(), self.get_namespace())
                       for t in cfg['topics'] if t}
        self.all_topics = cfg['all_topics']
        try:
            self.writer = BagWriter(self.uri, max_bagfile_size=cfg['max_bag_size'],
                                    max_bagfile_duration=int(cfg['max_bag_duration'] * 1e9),
                                    chunk_size=cfg['chunk_size'] or None,
                                    flush_period=cfg['flush_period'],
                                    preset=cfg['storage_preset_profile'])
        except (FileExistsError, OSError) as exc:
            raise ConfigError(str(exc)) from None
        self.subscriptions_by_topic: Dict[str, Any] = {}
        self.counts: Dict[str, int] = {}
        self._skipped: set = set()
        self._sim = bool(self.get_parameter('use_sim_time').value)
        self._clock = self.get_clock()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(cfg['discovery_period'], self.discover, clock=steady)
        self.create_timer(cfg['flush_period'] / 4.0, self._tick, clock=steady)
        self.get_logger().info(f'recording to {self.uri} '
                               f"({'all topics' if self.all_topics else sorted(self.wanted)})")
        self.discover()

    # ------------------------------------------------------------------ discovery
    def _want(self, topic: str) -> bool:
        if topic in self.subscriptions_by_topic or topic in self._skipped:
            return False
        if self.all_topics:
            return not is_hidden(topic) or topic in self.wanted
        return topic in self.wanted

    def discover(self) -> None:
        """Subscribe to wanted topics that have a publisher now (graph polling)."""
        if self.writer is None or self.writer.closed:
            return
        if self._sim and self._clock.now().nanoseconds == 0:
            return  # rosbag2 waits for /clock before subscribing under sim time
        for topic, types in self.get_topic_names_and_types():
            if not self._want(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            type_name = types[0]
            if len(types) > 1:
                self.get_logger().warning(f'topic {topic} has several types {types}: '
                                          f'recording {type_name}')
            try:
                cls = msgdefs.message_class(type_name)
            except (ImportError, AttributeError, ValueError) as exc:
                self._skipped.add(topic)
                self.get_logger().warning(f"Ignoring topic '{topic}' of type {type_name}: "
                                          f'type not installed ({exc})')
                continue
            infos = [i for i in infos if i.topic_type == type_name] or infos
            offers = [offered_profile(i.qos_profile) for i in infos]
            hashes = {str(i.topic_type_hash) for i in infos}
            type_hash = hashes.pop() if len(hashes) == 1 else ''
            if not type_hash.startswith('RIHS01_'):
                type_hash = msgdefs.type_hash(type_name)
            self._subscribe(topic, type_name, cls, offers, type_hash)

    def _subscribe(self, topic: str, type_name: str, cls: type, offers: List[dict],
                   type_hash: str) -> None:
        tid = self.writer.create_topic(topic, type_name, 'cdr', offers, type_hash)
        write = self.writer.write
        counts = self.counts
        counts[topic] = 0
        if self._sim:
            now = self._clock.now

            def on_message(data: bytes) -> None:
                write(tid, now().nanoseconds, data)
                counts[topic] += 1
        else:
            time_ns = time.time_ns

            def on_message(data: bytes) -> None:
                write(tid, time_ns(), data)
                counts[topic] += 1
        qos = request_profile(offers, self.params['queue_depth'])
        self.subscriptions_by_topic[topic] = self.create_subscription(cls, topic, on_message,
                                                                      qos, raw=True)
        self.get_logger().info(f'subscribed to {topic} ({type_name}, '
                               f'{qos.reliability.short_key}, {qos.durability.short_key}, '
                               f'{len(offers)} publisher(s))')

    def _tick(self) -> None:
        if self.writer is not None and not self.writer.closed:
            self.writer.tick()

    # ------------------------------------------------------------------ shutdown
    def close(self) -> None:
        """Finalize the bag: summary, footer, final metadata records, metadata.yaml."""
        if self.writer is None or self.writer.closed:
            return
        for sub in list(self.subscriptions_by_topic.values()):
            try:
                self.destroy_subscription(sub)
            except Exception:  # noqa: BLE001 - context already shut down: nothing to stop
                pass
        md = self.writer.close()
        self.get_logger().info(f'closed {self.uri}: {md.message_count} messages in '
                               f'{len(md.files)} file(s)')


#: the recorder's former spellings, kept for one release: old flag -> rosbag2's
DEPRECATED = {'--max-duration': '-d/--max-bag-duration', '--max-size': '-b/--max-bag-size'}
COMPRESSION_MODES = ('none', 'file', 'message')


def _add_args(parser: Any) -> None:
    """``ros2 bag record``'s flags (rosbag2 Jazzy, ros2bag/verb/record.py) that apply here."""
    parser.add_argument('topics_positional', nargs='*', default=[], metavar='TOPIC',
                        help="topics to record (as rosbag2; default: the package's topics)")
    parser.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                        help='topics to record')
    parser.add_argument('-o', '--output', default=None, metavar='DIR',
                        help='bag directory to create (default rosbag2_<date>-<time>)')
    parser.add_argument('-a', '--all', action='store_true',
                        help='record all topics except hidden ones')
    parser.add_argument('-d', '--max-bag-duration', type=float, default=None, metavar='S',
                        help='split into files of at most S seconds (0 = no split)')
    parser.add_argument('-b', '--max-bag-size', type=int, default=None, metavar='B',
                        help='split into files of about B bytes (0 = no split)')
    parser.add_argument('-s', '--storage', choices=('mcap',), default='mcap',
                        help="storage plugin: mcap only (rosbag2 Jazzy's default)")
    parser.add_argument('--storage-preset-profile', choices=tuple(PRESETS), default=None,
                        help=f'MCAP writer preset, as rosbag2 (default {DEFAULT_PRESET}; '
                        'zstd_fast / zstd_small compress the chunks)')
    parser.add_argument('--compression-mode', choices=COMPRESSION_MODES, default='none',
                        help="rosbag2's file/message compression: only none here (use "
                        '--storage-preset-profile zstd_fast for compressed MCAP chunks)')
    parser.add_argument('--compression-format', choices=('zstd',), default='',
                        help='has no effect without a compression mode, as in rosbag2')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='stamp with /clock (use_sim_time), as rosbag2')
    parser.add_argument('--max-duration', dest='old_max_duration', type=float, default=None,
                        help='deprecated: -d/--max-bag-duration')
    parser.add_argument('--max-size', dest='old_max_size', type=int, default=None,
                        help='deprecated: -b/--max-bag-size')


def _looks_like_a_path(name: str) -> bool:
    """A relative name, one no topic can have (``-``, ``.``), or an absolute name whose parent
    directory exists (``/tmp/run``; ``/joint_states`` and ``/robot1/joint_states`` are
    topics)."""
    if not name.startswith('/') or not re.fullmatch(r'[A-Za-z0-9_/~{}]+', name):
        return True
    parent = os.path.dirname(name.rstrip('/'))
    return parent not in ('', '/') and os.path.isdir(parent)


def interpret(ns: Any) -> tuple:
    """The parsed command line -> (parameter values, deprecation lines, error or '').

    rosbag2 takes topics positionally and the bag with ``-o``; the recorder used to take the
    bag positionally. One positional with no ``-o`` is still read as the bag directory, with a
    deprecation line, beside ``--topics`` / ``-a`` (which rosbag2 does not combine with
    positional topics) or when it looks like a path (:func:`_looks_like_a_path`).
    """
    notes: List[str] = []
    positional, output = list(ns.topics_positional), ns.output
    if output is None and len(positional) == 1 and (ns.topics or ns.all
                                                    or _looks_like_a_path(positional[0])):
        output = positional.pop()
        notes.append(f'a bag directory as positional argument is deprecated (rosbag2 takes '
                     f'topics there): use -o {output}')
    values: Dict[str, Any] = {}
    if output:
        values['uri'] = output
    topics = positional + list(ns.topics)
    if topics:
        values['topics'] = topics
    if ns.all:
        values['all_topics'] = True
    duration, size = ns.max_bag_duration, ns.max_bag_size
    for old, value in (('--max-duration', ns.old_max_duration), ('--max-size', ns.old_max_size)):
        if value is not None:
            notes.append(f'{old} is deprecated: use {DEPRECATED[old]}')
    duration = ns.old_max_duration if duration is None else duration
    size = ns.old_max_size if size is None else size
    if duration is not None:
        values['max_bag_duration'] = float(duration)
    if size is not None:
        values['max_bag_size'] = int(size)
    if ns.storage_preset_profile is not None:
        values['storage_preset_profile'] = ns.storage_preset_profile
    if ns.use_sim_time:
        values['use_sim_time'] = True
    error = ''
    if ns.compression_mode != 'none':
        error = (f'--compression-mode {ns.compression_mode} is not supported: MCAP bags are '
                 'compressed by chunk, use --storage-preset-profile zstd_fast or zstd_small')
    return values, notes, error


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force recorder [TOPIC ...] [-o DIR] [-a] [-d S] [-b B]
    [--storage-preset-profile P] [--ros-args ...]``."""
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.runtime import split_args
    description = ("Record topics into a rosbag2-compatible MCAP bag, with ros2 bag record's "
                   'flags.')
    ns, _ = split_args(argv, description, _add_args)
    values, notes, error = interpret(ns)
    uri = values.get('uri')
    if not error and uri and os.path.exists(uri):
        error = f'{uri}: bag directory already exists, not overwriting it'
    if error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    overrides = [Parameter(k, value=v) for k, v in values.items()]
    return run(lambda ns: RecorderNode(parameter_overrides=overrides, notes=notes),
               description, argv, _add_args)


if __name__ == '__main__':
    sys.exit(main())
