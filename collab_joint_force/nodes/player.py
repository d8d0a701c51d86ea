"""``player``: play a bag, publishing the stored bytes unchanged at the recorded timing.

``player <bag> [-r R] [--topics T ...] [-m FROM:=TO ...] [--start-offset S] [-l] [--clock [HZ]]
[-d S] [--ros-args ...]``: ``ros2 bag play``'s flags (rosbag2 Jazzy) and spellings. The bag is a
directory (read through its metadata.yaml) or a bare ``.mcap`` file, written by our recorder or
by rosbag2 (``docs/bags.md``, "Playback"): messages are published as the raw serialized bytes
(``Publisher.publish(bytes)``, never re-serialized) in log-time order, message *k* at
``t0 + (log_time_k - start) / rate``, with the publisher QoS adapted from the recorded offers
(``adapt_offer_to_recorded_offers``: the offer with keep_last(10) when all offers agree, else
keep_last(10) / reliable / volatile).

* Topics whose type is not installed are skipped with a warning, as rosbag2 does ("Ignoring a
  topic ..."); service-event topics of an installed type are published like any topic;
  unindexed and truncated files play what is whole (file order when there is no index).
* Before the first message (after ``delay``) the player waits up to ``wait_for_subscribers``
  (5 s) for the subscribers to be discovered and matched (:meth:`PlayerNode.wait_for_matching`;
  a message published before its subscriber is matched is lost); a timeout warns.
* ``--clock`` publishes /clock (the bag time at the current playback position) at the given
  rate (default 40 Hz, as rosbag2), so a graph with ``use_sim_time`` runs on the bag's time.
* A file that is not MCAP or a directory that is not a bag: one line naming it, exit code 2.
* A metadata.yaml that disagrees with its files (counts, topics, types, times): the files are
  played as they are (timing from their first message), one warning per mismatch, once.

The timing loop runs in its own thread; the executor only serves the node's services. The
parameters are :mod:`collab_joint_force.schemas.player`.
"""

from __future__ import annotations

import fnmatch
import sys
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from collab_joint_force import qos as named_qos
from collab_joint_force.bag import msgdefs
from collab_joint_force.bag.metadata import adapt_offer_to_recorded_offers, duration_ns, INT64_MAX
from collab_joint_force.bag.storage import Bag, BagError
from collab_joint_force.nodes.runtime import run
from collab_joint_force.params import ConfigError, NodeParameters
from collab_joint_force.schemas.player import SCHEMA, validate

#: the discovery wait ends once the matched counts have held this long [s]
SETTLE = 0.2


def _duration(d: Dict[str, int]) -> Duration:
    ns = duration_ns(d)
    return Duration() if ns >= INT64_MAX else Duration(nanoseconds=ns)


def publisher_profile(offers: List[dict]) -> QoSProfile:
    """rosbag2's playback QoS for a topic's recorded offers, as an rclpy QoSProfile."""
    p = adapt_offer_to_recorded_offers(offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(p['depth']),
        reliability=ReliabilityPolicy.get_from_short_key(p['reliability']),
        durability=DurabilityPolicy.get_from_short_key(p['durability']),
        deadline=_duration(p['deadline']), lifespan=_duration(p['lifespan']),
        liveliness=LivelinessPolicy.get_from_short_key(p['liveliness']),
        liveliness_lease_duration=_duration(p['liveliness_lease_duration']),
        avoid_ros_namespace_conventions=p['avoid_ros_namespace_conventions'])


def _unmatched_text(state: Sequence[Tuple[str, int, int]], timeout: float) -> str:
    """The warning for a discovery wait that timed out (``state`` as ``_match_state``)."""
    waiting = [f'{t} ({graph} on the graph, {matched} matched)'
               for t, graph, matched in state if matched < graph]
    if waiting:
        return (f'after {timeout:g} s (wait_for_subscribers) not every subscription has '
                f'matched (incompatible QoS or type?): {", ".join(waiting)}; playing anyway')
    return (f'no subscription to a played topic appeared within {timeout:g} s '
            '(wait_for_subscribers); playing anyway')


def selected(topic: str, patterns: List[str]) -> bool:
    """True when ``topic`` matches one of the fnmatch ``patterns`` (``a/b`` means ``/a/b``)."""
    return any(fnmatch.fnmatchcase(topic, p if p[0] in '/*?[' else '/' + p)
               for p in patterns if p)


class PlayerNode(Node):
    """The player. ``exit_when_done`` shuts the context down after the last message.

    ``node_kwargs`` go to rclpy's Node (context, parameter_overrides, cli_args for remaps).
    """

    def __init__(self, node_name: str = 'player', exit_when_done: bool = False,
                 on_done: Optional[Callable[[], None]] = None, **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.params = NodeParameters(self, SCHEMA, validate)
        cfg = self.params.values
        if not cfg['bag']:
            raise ConfigError('no bag given (parameter bag)')
        try:
            self.bag = Bag(cfg['bag'])
        except BagError as exc:
            raise ConfigError(str(exc)) from None
        for warning in self.bag.file_warnings() + [str(m) for m in self.bag.mismatches]:
            self.get_logger().warning(warning)
        self.rate = cfg['rate']
        self.publishers_by_topic: Dict[str, Any] = {}
        self.skipped: Dict[str, str] = {}
        self.published: Dict[str, int] = {}
        for name, info in sorted(self.bag.topics.items()):
            if not selected(name, cfg['topics']):
                continue
            reason = self._unplayable(info)
            if reason:
                self.skipped[name] = reason
                self.get_logger().warning(f"Ignoring a topic '{name}', reason: {reason}")
                continue
            cls = msgdefs.message_class(info.type)
            self.publishers_by_topic[name] = self.create_publisher(
                cls, name, publisher_profile(info.offered_qos_profiles))
            self.published[name] = 0
        self.clock_pub = None
        if cfg['clock_rate'] > 0.0:
            from rosgraph_msgs.msg import Clock as ClockMsg
            self._clock_cls = ClockMsg
            self.clock_pub = self.create_publisher(ClockMsg, '/clock', named_qos.CLOCK)
        self.done = False
        self.error: Optional[str] = None
        self._exit_when_done = exit_when_done
        self._on_done = on_done
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='player', daemon=True)
        self._thread.start()

    @staticmethod
    def _unplayable(info: Any) -> str:
        if info.serialization_format != 'cdr':
            return f'serialization format {info.serialization_format!r} is not cdr'
        try:
            msgdefs.message_class(info.type)
        except (ImportError, AttributeError, ValueError) as exc:
            return f"type '{info.type}' is not installed ({exc})"
        return ''

    # ------------------------------------------------------------------ playback thread
    def _run(self) -> None:
        try:
            cfg = self.params.values
            if cfg['delay'] > 0.0 and self._stop.wait(cfg['delay']):
                return
            self.wait_for_matching(cfg['wait_for_subscribers'])
            while not self._stop.is_set():
                self._play_once(int(cfg['start_offset'] * 1e9))
                if not cfg['loop'] or not self.publishers_by_topic:
                    break
        except Exception as exc:  # noqa: BLE001 - reported, and the node still exits
            self.error = f'{type(exc).__name__}: {exc}'
            self.get_logger().error(f'playback failed: {self.error}')
        finally:
            self.done = True
            if self._on_done is not None:
                self._on_done()
            if self._exit_when_done and not self._stop.is_set():
                self.context.try_shutdown()

    def _match_state(self) -> Tuple[Tuple[str, int, int], ...]:
        """(topic, subscriptions on the graph, subscriptions matched) of each publisher."""
        return tuple((t, self.count_subscribers(p.topic_name), p.get_subscription_count())
                     for t, p in sorted(self.publishers_by_topic.items()))

    def wait_for_matching(self, timeout: float, settle: float = SETTLE) -> bool:
        """Wait for the subscribers of the played topics; True when all were matched in time.

        A new process starts with an empty graph: comparing matched subscriptions with the
        graph's count right away compares 0 with 0 and plays before anyone is discovered (the
        start of the bag was lost). So the wait ends when at least one subscription to a played
        topic is on the graph, every subscription on the graph has matched its publisher, and
        these counts have not changed for ``settle`` s (subscribers discovered in the same
        round). After ``timeout`` s it warns, naming what it was waiting for, and plays anyway;
        ``timeout`` 0 plays at once.
        """
        if timeout <= 0.0 or not self.publishers_by_topic:
            return True
        deadline = time.monotonic() + timeout
        last: Optional[tuple] = None
        since = time.monotonic()
        while not self._stop.is_set():
            state = self._match_state()
            now = time.monotonic()
            if state != last:
                last, since = state, now
            seen = any(graph for _, graph, _ in state)
            if seen and all(matched >= graph for _, graph, matched in state) \
                    and now - since >= settle:
                self.get_logger().info(
                    f'{sum(m for _, _, m in state)} subscription(s) matched after '
                    f'{now - deadline + timeout:.2f} s; playing')
                return True
            if now >= deadline:
                self.get_logger().warning(_unmatched_text(state, timeout))
                return False
            self._stop.wait(0.01)
        return False

    def _play_once(self, offset_ns: int) -> None:
        if not self.publishers_by_topic:
            return
        start = self.bag.metadata.starting_time
        if start >= INT64_MAX:
            start = next((m.log_time for m in self.bag.messages()), 0)
        origin = start + offset_ns
        self._origin = origin
        self._t0 = time.monotonic()
        self._next_clock = self._t0
        pubs = self.publishers_by_topic
        counts = self.published
        for m in self.bag.messages(list(pubs), origin if offset_ns else None):
            if m.log_time < origin:
                continue
            target = self._t0 + (m.log_time - origin) * 1e-9 / self.rate
            if not self._sleep_until(target):
                return
            pubs[m.topic].publish(bytes(m.data))
            counts[m.topic] += 1

    def _sleep_until(self, target: float) -> bool:
        period = 1.0 / self.params['clock_rate'] if self.clock_pub is not None else None
        while not self._stop.is_set():
            now = time.monotonic()
            if period is not None and now >= self._next_clock:
                self._publish_clock(now)
                self._next_clock += period * max(1, int((now - self._next_clock) / period))
            wake = target if period is None else min(target, self._next_clock)
            if now >= target:
                return True
            self._stop.wait(max(0.0, wake - now))
        return False

    def _publish_clock(self, now: float) -> None:
        bag_ns = self._origin + int((now - self._t0) * self.rate * 1e9)
        msg = self._clock_cls()
        msg.clock.sec, msg.clock.nanosec = divmod(max(bag_ns, 0), 1_000_000_000)
        self.clock_pub.publish(msg)

    def close(self) -> None:
        """Stop the playback thread."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)


def _add_args(parser: Any) -> None:
    """``ros2 bag play``'s flags (rosbag2 Jazzy, ros2bag/verb/play.py) that apply here."""
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('-s', '--storage', choices=('mcap',), default='mcap',
                        help='storage plugin: mcap only (detected from the files anyway)')
    parser.add_argument('-r', '--rate', type=float, default=None, metavar='R',
                        help='speed factor (default 1.0)')
    parser.add_argument('--topics', nargs='+', metavar='T', help='topics to play')
    parser.add_argument('--remap', '-m', nargs='+', default=[], metavar='FROM:=TO',
                        help='topic remappings')
    parser.add_argument('--start-offset', type=float, default=None, metavar='S',
                        help='start S seconds into the bag')
    parser.add_argument('-l', '--loop', action='store_true', help='play in a loop')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, default=None,
                        metavar='HZ', help='publish /clock (default 40 Hz)')
    parser.add_argument('-d', '--delay', type=float, default=None, metavar='S',
                        help='wait S seconds before playing (then up to wait_for_subscribers '
                        'for the subscribers to match)')


def _overrides(ns: Any) -> List[Any]:
    from rclpy.parameter import Parameter
    out = [Parameter('bag', value=ns.bag)]
    for name, value in (('rate', ns.rate), ('start_offset', ns.start_offset),
                        ('clock_rate', ns.clock), ('delay', ns.delay)):
        if value is not None:
            out.append(Parameter(name, value=float(value)))
    if ns.topics:
        out.append(Parameter('topics', value=list(ns.topics)))
    if ns.loop:
        out.append(Parameter('loop', value=True))
    return out


def remap_args(remaps: List[str]) -> List[str]:
    """``FROM:=TO`` entries -> node ``cli_args``; ValueError on a malformed one."""
    args: List[str] = []
    for r in remaps:
        src, sep, dst = r.partition(':=')
        if not sep or not src or not dst:
            raise ValueError(f'remap {r!r} is not FROM:=TO')
        args += ['-r', r]
    return ['--ros-args'] + args if args else []


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force player <bag> [options] [--ros-args ...]``."""
    from collab_joint_force.nodes.runtime import split_args
    description = 'Play a rosbag2 MCAP bag (directory or .mcap file).'
    ns, _ = split_args(argv, description, _add_args)
    try:
        Bag(ns.bag)
        cli = remap_args(ns.remap)
    except (BagError, ValueError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2

    def factory(ns: Any) -> PlayerNode:
        return PlayerNode(exit_when_done=True, parameter_overrides=_overrides(ns),
                          cli_args=cli)
    return run(factory, description, argv, _add_args)


if __name__ == '__main__':
    sys.exit(main())
