"""recorder and player nodes: live round trip, rosbag2 fixtures, signals, bad input.

Every test works in its own namespace (``/bagtest_<pid>_<n>``) so parallel runs on the same
ROS domain cannot leak messages into a bag.
"""

from __future__ import annotations

import itertools
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, List

import pytest

from conftest import ALL_ROSBAG2, spin_until

_N = itertools.count()
REPO = pathlib.Path(__file__).resolve().parents[1]
#: the recorder's flush_period (1 s) + its tick (flush_period / 4) + delivery slack
LOSS_WINDOW = 1.5


def _ns() -> str:
    return f'/bagtest_{os.getpid()}_{next(_N)}'


def _params(**kw: object) -> list:
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in kw.items()]


class _Probe:
    """Raw subscriptions (depth 1000) capturing every message of some topics."""

    def __init__(self, context: object, ns: str, topics: Dict[str, type],
                 best_effort: tuple = ()) -> None:
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.node = Node('bag_probe', namespace=ns, context=context)
        self.got: Dict[str, List[bytes]] = {t: [] for t in topics}
        for topic, cls in topics.items():
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT
                             if topic in best_effort else ReliabilityPolicy.RELIABLE)
            self.node.create_subscription(cls, topic, self.got[topic].append, qos, raw=True)


def _read_all(target: pathlib.Path) -> Dict[str, List[bytes]]:
    """rosbags AnyReader: topic -> raw messages (each one deserialized on the way)."""
    from rosbags.highlevel import AnyReader
    out: Dict[str, List[bytes]] = {}
    with AnyReader([target]) as r:
        for con, _, raw in r.messages():
            r.deserialize(raw, con.msgtype)
            out.setdefault(con.topic, []).append(bytes(raw))
    return out


def _recorder(context: object, ns: str, uri: pathlib.Path, topics: List[str]):
    from collab_joint_force.nodes.recorder import RecorderNode
    return RecorderNode(namespace=ns, context=context,
                        parameter_overrides=_params(uri=str(uri), topics=topics))


def test_record_closed_loop_and_read_back_everywhere(context: object, executor: object,
                                                     tmp_path: pathlib.Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64MultiArray, String
    from collab_joint_force.bag import Bag
    from collab_joint_force.bag.mcap_io import read_summary
    from collab_joint_force.bag.metadata import parse_qos
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.player import PlayerNode
    from collab_joint_force.nodes.sim_bridge import SimBridge
    ns = _ns()
    loop = {'joint_states': JointState, 'external_torque': JointState, 'contact': Bool,
            'sim_bridge/ground_truth': JointState}
    probe = _Probe(context, ns, dict(loop, pattern=Float64MultiArray, latched=String),
                   best_effort=('pattern',))
    pattern = probe.node.create_publisher(Float64MultiArray, 'pattern', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    latched = probe.node.create_publisher(String, 'latched', QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    latched.publish(String(data='published before the recorder started'))
    uri = tmp_path / 'loop'
    rec = _recorder(context, ns, uri, list(loop) + ['pattern', 'latched'])
    nodes = [SimBridge(namespace=ns, context=context), ObserverNode(namespace=ns,
                                                                    context=context)]
    for n in [probe.node, rec] + nodes:
        executor.add_node(n)
    wanted = {f'{ns}/{t}' for t in list(loop) + ['pattern', 'latched']}
    assert spin_until(executor, lambda: set(rec.subscriptions_by_topic) == wanted, 10.0), \
        sorted(rec.subscriptions_by_topic)
    assert spin_until(executor, lambda: pattern.get_subscription_count() >= 2, 5.0)
    sent: List[float] = []

    def publish_pattern() -> None:
        if len(sent) < 500:
            sent.append(float(len(sent)))
            pattern.publish(Float64MultiArray(data=[sent[-1], 2.5]))
    probe.node.create_timer(0.004, publish_pattern)
    assert spin_until(executor, lambda: len(sent) >= 500, 10.0)
    assert spin_until(executor, lambda: rec.counts[f'{ns}/pattern'] >= 500, 3.0)
    for n in nodes:
        executor.remove_node(n)
    spin_until(executor, lambda: False, 0.3)   # drain events already queued for them
    for n in nodes:
        n.destroy_node()
    rec.close()
    # --- the three readers agree with what the probe saw -----------------------------------
    mcap_file = uri / 'loop_0.mcap'
    by_dir, by_file = _read_all(uri), _read_all(mcap_file)
    ours = {}
    for m in Bag(str(uri)).messages():
        ours.setdefault(m.topic, []).append(m.data)
    assert by_dir == by_file == ours
    for topic, msgs in by_dir.items():
        seen = probe.got[topic[len(ns) + 1:]]
        assert len(msgs) > 0 and msgs == seen[seen.index(msgs[0]):][:len(msgs)], topic
    assert len(by_dir[f'{ns}/joint_states']) > 500 and len(by_dir[f'{ns}/contact']) > 5
    assert len(by_dir[f'{ns}/pattern']) == 500 and len(by_dir[f'{ns}/latched']) == 1
    with open(mcap_file, 'rb') as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    assert len(decoded) == sum(len(v) for v in by_dir.values())
    assert [d.decoded_message.data[0] for d in decoded if d.channel.topic.endswith('pattern')
            ] == sent
    # --- metadata.yaml agrees with the file: counts, times, QoS -----------------------------
    md = Bag(str(uri)).metadata
    s = read_summary(str(mcap_file))
    assert s.complete and s.indexed and md.message_count == s.statistics.message_count
    assert md.starting_time == s.statistics.message_start_time
    assert md.duration == s.statistics.message_end_time - s.statistics.message_start_time
    chan = {c.topic: c for c in s.channels.values()}
    for t in md.topics:
        assert t.message_count == len(by_dir.get(t.name, [])), t.name
        assert parse_qos(chan[t.name].metadata['offered_qos_profiles']) == \
            t.offered_qos_profiles
        assert t.type_description_hash == chan[t.name].metadata['topic_type_hash'] != ''
    qos = {t.name: t.offered_qos_profiles for t in md.topics}
    assert qos[f'{ns}/pattern'][0]['reliability'] == 'best_effort'
    assert qos[f'{ns}/latched'][0]['durability'] == 'transient_local'
    assert qos[f'{ns}/joint_states'][0]['reliability'] == 'reliable'
    assert rec.subscriptions_by_topic[f'{ns}/pattern'].qos_profile.reliability == \
        ReliabilityPolicy.BEST_EFFORT
    # --- and our player publishes exactly those bytes, in order -----------------------------
    for got in probe.got.values():
        got.clear()
    player = PlayerNode(namespace=ns, context=context,
                        parameter_overrides=_params(bag=str(uri), rate=4.0))
    executor.add_node(player)
    assert spin_until(executor, lambda: player.done, 10.0) and player.error is None
    total = sum(len(v) for v in by_dir.values())
    spin_until(executor, lambda: sum(len(v) for v in probe.got.values()) >= total, 3.0)
    for topic, msgs in by_dir.items():
        assert probe.got[topic[len(ns) + 1:]] == msgs, topic
    player.close()


def test_reprocess_gives_the_live_estimate(context: object, executor: object,
                                           tmp_path: pathlib.Path) -> None:
    """Recorded joint states through the offline path == the live observer's output."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from collab_joint_force import qos
    from collab_joint_force.bag import Bag
    from collab_joint_force.replay.reprocess import reprocess
    from collab_joint_force.conversions import fill_joint_state
    from collab_joint_force.core.dynamics import SingleJoint
    from collab_joint_force.nodes.observer import ObserverNode
    ns = _ns()
    obs = ObserverNode(namespace=ns, context=context,
                       parameter_overrides=_params(Ka=4000.0, Kb=0.035))
    probe = _Probe(context, ns, {'external_torque': JointState})
    feed = probe.node.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
    rec = _recorder(context, ns, tmp_path / 'live', ['joint_states', 'external_torque'])
    for n in (obs, probe.node, rec):
        executor.add_node(n)
    assert spin_until(executor, lambda: len(rec.subscriptions_by_topic) == 2, 10.0)
    assert spin_until(executor, lambda: feed.get_subscription_count() >= 2, 5.0)
    out = probe.got['external_torque']
    t = [100.0]

    def step() -> bool:
        if len(out) * 1 >= len(t) - 1:
            t.append(t[-1] + 0.002)
            tau_ext = 2.0 if len(t) > 150 else 0.0
            tau = float(SingleJoint().gravity(0.3)) - tau_ext + 0.001 * (len(t) % 7)
            feed.publish(fill_joint_state(JointState(), t[-1], ['joint1'], [0.3], [0.0],
                                          [tau]))
        return len(out) >= 300
    assert spin_until(executor, step, 20.0)
    assert spin_until(executor, lambda: rec.counts[f'{ns}/external_torque'] >= 300, 3.0)
    rec.close()
    rep = reprocess(str(tmp_path / 'live'), str(tmp_path / 'offline'),
                    {'Ka': 4000.0, 'Kb': 0.035}, copy_inputs=False, namespace=ns)
    assert rep.inputs >= 300
    live = [deserialize_message(d, JointState).effort[0] for d in out]
    offline = [deserialize_message(m.data, JointState).effort[0]
               for m in Bag(str(tmp_path / 'offline')).messages([f'{ns}/external_torque'])]
    assert offline[:len(live)] == live and abs(live[-1] - 2.0) < 0.05


def test_rosbag2_fixtures_play(context: object, executor: object, rosbag2: Callable) -> None:
    """Installed types arrive byte-identical, the others are skipped with a warning."""
    from rcl_interfaces.msg import Log, ParameterEvent
    from std_msgs.msg import String
    from collab_joint_force.bag import Bag
    from collab_joint_force.nodes.player import PlayerNode, remap_args
    ns = _ns()
    root = rosbag2(*ALL_ROSBAG2)
    remaps = [f'/{t}:={ns}/{t}' for t in ('rosout', 'parameter_events', 'topic')]
    probe = _Probe(context, ns, {'rosout': Log, 'parameter_events': ParameterEvent,
                                 'topic': String})
    executor.add_node(probe.node)
    installed = {'/rosout', '/parameter_events', '/topic'}
    for name in ('talker', 'only_topics/only_topics.mcap', 'cdr_test',
                 'bag_with_topics_and_service_events'):
        bag = Bag(str(root / name))
        want: Dict[str, List[bytes]] = {}
        for m in bag.messages():
            want.setdefault(m.topic, []).append(m.data)
        for got in probe.got.values():
            got.clear()
        player = PlayerNode(context=context, cli_args=remap_args(remaps),
                            parameter_overrides=_params(bag=str(root / name), rate=20.0))
        executor.add_node(player)
        assert spin_until(executor, lambda: player.done, 10.0) and player.error is None, name
        assert set(player.skipped) == set(bag.topics) - installed, name
        assert all('not installed' in why for why in player.skipped.values())
        for topic in installed & set(want):
            got = probe.got[topic[1:]]
            assert spin_until(executor, lambda: all(d in got for d in want[topic]), 3.0), \
                (name, topic)
            assert player.published[topic] == len(want[topic])
        executor.remove_node(player)
        player.close()
        player.destroy_node()


# ------------------------------------------------------------------------------ subprocesses
def _spawn_recorder(uri: pathlib.Path, topic: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'collab_joint_force.nodes.recorder',
                             str(uri), '--topics', topic], env=dict(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _publish_then_signal(executor: object, node: object, pub: object, sig: int,
                         proc: subprocess.Popen, before: float, after: float = 0.3) -> tuple:
    """Publish String(seq) at 500 Hz from a timer; send ``sig`` after ``before`` s.

    Returns (publish times, time of the signal).
    """
    from std_msgs.msg import String
    times: List[float] = []
    t_sig = [None]
    t0 = time.monotonic()

    def tick() -> None:
        now = time.monotonic()
        pub.publish(String(data=str(len(times))))
        times.append(now)
        if t_sig[0] is None and now - t0 >= before:
            proc.send_signal(sig)
            t_sig[0] = now
    timer = node.create_timer(0.002, tick)
    try:
        assert spin_until(executor, lambda: t_sig[0] is not None
                          and time.monotonic() - t_sig[0] >= after, before + after + 5.0)
    finally:
        node.destroy_timer(timer)
    return times, t_sig[0]


def _seqs(target: pathlib.Path, topic: str) -> List[int]:
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    from collab_joint_force.bag import Bag
    return [int(deserialize_message(m.data, String).data)
            for m in Bag(str(target)).messages([topic])]


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_finalizes_a_complete_bag(context: object, executor: object,
                                         tmp_path: pathlib.Path, sig: int) -> None:
    from rclpy.node import Node
    from std_msgs.msg import String
    from collab_joint_force.bag.mcap_io import read_summary
    topic = f'{_ns()}/chatter'
    uri = tmp_path / 'sig'
    proc = _spawn_recorder(uri, topic)
    node = Node('bag_sig_pub', context=context)
    pub = node.create_publisher(String, topic, 10)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 20.0)
        times, t_sig = _publish_then_signal(executor, node, pub, sig, proc, before=1.5)
        out, _ = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out
    assert (uri / 'metadata.yaml').is_file()
    s = read_summary(str(uri / 'sig_0.mcap'))
    assert s.complete and s.indexed
    seqs = _seqs(uri, topic)
    sent_before = sum(1 for t in times if t < t_sig - 0.1)
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) and seqs[0] == 0
    assert len(seqs) >= sent_before
    assert len(_read_all(uri)[topic]) == len(seqs)


def test_sigkill_then_recover_loses_at_most_the_window(context: object, executor: object,
                                                       tmp_path: pathlib.Path,
                                                       capsys: pytest.CaptureFixture) -> None:
    from rclpy.node import Node
    from std_msgs.msg import String
    from collab_joint_force.replay.tool import main as tool_main
    topic = f'{_ns()}/chatter'
    uri = tmp_path / 'kill'
    proc = _spawn_recorder(uri, topic)
    node = Node('bag_kill_pub', context=context)
    pub = node.create_publisher(String, topic, 10)
    executor.add_node(node)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 20.0)
        times, t_kill = _publish_then_signal(executor, node, pub, signal.SIGKILL, proc,
                                             before=2.5, after=0.1)
        proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert not (uri / 'metadata.yaml').exists()
    assert tool_main(['recover', str(uri)]) == 0
    assert 'rebuilt' in capsys.readouterr().out
    seqs = _seqs(uri, topic)
    must_have = sum(1 for t in times if t < t_kill - LOSS_WINDOW)
    print(f'SIGKILL: published {len(times)}, recovered {len(seqs)}, lost window '
          f'{t_kill - times[len(seqs)] if len(seqs) < len(times) else 0.0:.3f} s')
    assert seqs == list(range(len(seqs))), 'a gap before the loss window'
    assert len(seqs) >= must_have > 50, (len(seqs), must_have)
    assert len(_read_all(uri)[topic]) == len(seqs)


# ------------------------------------------------------------------------------ bad input
def test_bad_input_exit_code_2(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    from collab_joint_force.nodes.player import main as player_main
    from collab_joint_force.nodes.recorder import main as recorder_main
    (tmp_path / 'text.mcap').write_text('not a bag at all')
    (tmp_path / 'empty.mcap').write_bytes(b'')
    (tmp_path / 'dir').mkdir()
    for target, why in (('text.mcap', 'not an MCAP'), ('empty.mcap', 'empty'),
                        ('dir', 'not a bag directory'), ('nothing', 'no such file')):
        assert player_main(['player', str(tmp_path / target)]) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and str(tmp_path / target) in err and why in err, err
    assert recorder_main(['recorder', '-o', str(tmp_path / 'dir')]) == 2
    assert 'already exists' in capsys.readouterr().err
    proc = subprocess.run([sys.executable, '-m', 'collab_joint_force.nodes.player',
                           str(tmp_path / 'text.mcap'), '--ros-args', '-r', '__ns:=/x'],
                          capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == 2 and proc.stderr.count('\n') == 1, proc.stderr


def test_player_plays_what_is_whole_of_a_truncated_file(context: object, executor: object,
                                                        tmp_path: pathlib.Path) -> None:
    import shutil
    from std_msgs.msg import String
    from collab_joint_force.bag.mcap_io import scan
    from collab_joint_force.bag.storage import BagWriter
    from collab_joint_force.nodes.player import PlayerNode
    ns = _ns()
    w = BagWriter(str(tmp_path / 'b'), chunk_size=4096)
    tid = w.create_topic(f'{ns}/chatter', 'std_msgs/msg/String')
    for i in range(400):
        text = str(i).encode() + b'\x00'
        w.write(tid, 1_000_000_000 + i * 1_000_000,
                b'\x00\x01\x00\x00' + len(text).to_bytes(4, 'little') + text)
    w.close()
    cut = tmp_path / 'cut.mcap'
    shutil.copy(tmp_path / 'b' / 'b_0.mcap', cut)
    with open(cut, 'r+b') as f:
        f.truncate(cut.stat().st_size // 2)
    whole = [m.data for m in scan(str(cut))]
    probe = _Probe(context, ns, {'chatter': String})
    executor.add_node(probe.node)
    player = PlayerNode(context=context, parameter_overrides=_params(bag=str(cut), rate=5.0))
    executor.add_node(player)
    assert spin_until(executor, lambda: player.done, 10.0) and player.error is None
    assert spin_until(executor, lambda: len(probe.got['chatter']) >= len(whole), 3.0)
    assert probe.got['chatter'] == whole and 50 < len(whole) < 400
    player.close()


def _tiny_bag(uri: pathlib.Path, topic: str, n: int = 100, period_ns: int = 10_000_000) -> list:
    from collab_joint_force.bag.storage import BagWriter
    w = BagWriter(str(uri))
    tid = w.create_topic(topic, 'std_msgs/msg/String')
    out = []
    for i in range(n):
        text = str(i).encode() + b'\x00'
        data = b'\x00\x01\x00\x00' + len(text).to_bytes(4, 'little') + text
        w.write(tid, 5_000_000_000 + i * period_ns, data)
        out.append(data)
    w.close()
    return out


def test_player_offset_loop_clock_and_remap(context: object, executor: object,
                                            tmp_path: pathlib.Path) -> None:
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from collab_joint_force.nodes.player import PlayerNode, remap_args
    ns = _ns()
    data = _tiny_bag(tmp_path / 'tiny', f'{ns}/chatter')     # 1 s of bag time
    probe = _Probe(context, ns, {'played': String, 'clock': Clock}, best_effort=('clock',))
    executor.add_node(probe.node)
    player = PlayerNode(context=context, cli_args=remap_args(
        [f'{ns}/chatter:={ns}/played', f'/clock:={ns}/clock']), parameter_overrides=_params(
        bag=str(tmp_path / 'tiny'), rate=5.0, start_offset=0.5, loop=True, clock_rate=100.0))
    executor.add_node(player)
    got = probe.got['played']
    assert spin_until(executor, lambda: len(got) >= 120, 10.0)
    player.close()
    assert player.error is None and got[:50] == data[50:] and got[50:100] == data[50:]
    from rclpy.serialization import deserialize_message
    clocks = [deserialize_message(c, Clock).clock for c in probe.got['clock']]
    secs = [c.sec + c.nanosec * 1e-9 for c in clocks]
    assert len(secs) > 10 and all(5.49 <= s <= 6.1 for s in secs), secs[:5]
    assert secs[1] > secs[0]


def test_recorder_uses_sim_time_under_use_sim_time(context: object, executor: object,
                                                   tmp_path: pathlib.Path) -> None:
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from collab_joint_force.bag import Bag
    from collab_joint_force.nodes.recorder import RecorderNode
    ns = _ns()
    probe = _Probe(context, ns, {})
    clock = probe.node.create_publisher(Clock, 'clock', 10)
    chatter = probe.node.create_publisher(String, 'chatter', 10)
    rec = RecorderNode(namespace=ns, context=context, cli_args=['--ros-args', '-r',
                                                                f'/clock:={ns}/clock'],
                       parameter_overrides=_params(uri=str(tmp_path / 'sim'),
                                                   topics=['chatter'], use_sim_time=True))
    for n in (probe.node, rec):
        executor.add_node(n)
    msg = Clock()
    msg.clock.sec = 42

    def ticking() -> bool:
        clock.publish(msg)
        return f'{ns}/chatter' in rec.subscriptions_by_topic
    assert spin_until(executor, ticking, 10.0)
    assert spin_until(executor, lambda: chatter.get_subscription_count() > 0, 5.0)
    chatter.publish(String(data='at 42 s'))
    assert spin_until(executor, lambda: rec.counts[f'{ns}/chatter'] == 1, 5.0)
    rec.close()
    (m,) = list(Bag(str(tmp_path / 'sim')).messages())
    assert m.log_time == 42_000_000_000


def test_recorder_topic_selection_and_validation() -> None:
    from collab_joint_force.nodes.recorder import default_uri, is_hidden
    from collab_joint_force.schemas.recorder import PACKAGE_TOPICS, SCHEMA, validate
    from collab_joint_force.params import defaults
    assert is_hidden('/a/_service_event') and is_hidden('/_x') and not is_hidden('/joint_states')
    cfg = defaults(SCHEMA)
    assert validate(cfg) == [] and cfg['topics'] == PACKAGE_TOPICS
    assert validate(dict(cfg, topics=[''])) and validate(dict(cfg, max_bag_size=1000))
    assert default_uri().startswith('rosbag2_')


def test_player_topic_patterns_and_qos() -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
    from collab_joint_force.bag.metadata import qos_dict
    from collab_joint_force.nodes.player import publisher_profile, remap_args, selected
    assert selected('/joint_states', ['joint_states']) and selected('/a/b', ['*'])
    assert selected('/ns/x', ['/ns/*']) and not selected('/other', ['/ns/*'])
    p = publisher_profile([qos_dict(reliability='best_effort',
                                    durability='transient_local')] * 2)
    assert (p.history, p.depth, p.reliability, p.durability) == (
        HistoryPolicy.KEEP_LAST, 10, ReliabilityPolicy.BEST_EFFORT,
        DurabilityPolicy.TRANSIENT_LOCAL)
    assert publisher_profile([]).reliability == ReliabilityPolicy.RELIABLE
    assert remap_args(['/a:=/b']) == ['--ros-args', '-r', '/a:=/b'] and remap_args([]) == []
    with pytest.raises(ValueError):
        remap_args(['/a=/b'])
