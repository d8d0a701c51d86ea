"""``recorder``: record topics, raw, into a rosbag2-Jazzy-layout MCAP bag directory.

``recorder <bag_dir> [--topics T ...] [--all] [--max-duration S] [--max-size B]
[--storage-preset-profile none|fastwrite|zstd_fast|zstd_small] [--ros-args ...]``. Every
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
import sys
import time
from typing import Any, Dict, List, Optional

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

    def __init__(self, node_name: str = 'recorder', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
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
        print(f'[recorder] closed {self.uri}: {md.message_count} messages in '
              f'{len(md.files)} file(s)', file=sys.stderr, flush=True)


def _add_args(parser: Any) -> None:
    parser.add_argument('bag_dir', nargs='?', default=None,
                        help='bag directory to create (default rosbag2_<date>-<time>)')
    parser.add_argument('--topics', nargs='+', metavar='T', help='topics to record')
    parser.add_argument('--all', action='store_true', help='record all (non-hidden) topics')
    parser.add_argument('--max-duration', type=float, metavar='S',
                        help='split into files of at most S seconds')
    parser.add_argument('--max-size', type=int, metavar='B',
                        help='split into files of about B bytes')
    parser.add_argument('--storage-preset-profile', choices=tuple(PRESETS), default=None,
                        help=f'MCAP writer preset, as rosbag2 (default {DEFAULT_PRESET})')


def _overrides(ns: Any) -> List[Any]:
    from rclpy.parameter import Parameter
    out = []
    if ns.bag_dir:
        out.append(Parameter('uri', value=ns.bag_dir))
    if ns.topics:
        out.append(Parameter('topics', value=list(ns.topics)))
    if ns.all:
        out.append(Parameter('all_topics', value=True))
    if ns.max_duration is not None:
        out.append(Parameter('max_bag_duration', value=float(ns.max_duration)))
    if ns.max_size is not None:
        out.append(Parameter('max_bag_size', value=int(ns.max_size)))
    if ns.storage_preset_profile is not None:
        out.append(Parameter('storage_preset_profile', value=ns.storage_preset_profile))
    return out


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force recorder <bag_dir> [options] [--ros-args ...]``."""
    from collab_joint_force.nodes.runtime import split_args
    description = 'Record topics into a rosbag2-compatible MCAP bag.'
    ns, _ = split_args(argv, description, _add_args)
    if ns.bag_dir and os.path.exists(ns.bag_dir):
        print(f'error: {ns.bag_dir}: bag directory already exists, not overwriting it',
              file=sys.stderr)
        return 2
    return run(lambda ns: RecorderNode(parameter_overrides=_overrides(ns)), description, argv,
               _add_args)


if __name__ == '__main__':
    sys.exit(main())
