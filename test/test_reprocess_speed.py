"""The fast offline path gives exactly what the slow one gives (speed: ``bench.bag_bench``).

* the observer stage runs :class:`ObserverCycle` sample by sample on both paths (there is no
  batch recursion of the observer any more: ``test_observer_cycle``), with the expectations
  interleaved; its ``collision`` is the live node's, byte for byte, in the closed loop below;
* the batch CDR decoders / encoders == the per-message ones; ``read_runs`` == ``Bag.messages``;
  ``write_rows`` == ``BagWriter.write`` (byte-identical files);
* ``reprocess`` (batch) == ``reprocess(batch=False)`` (message by message), byte for byte;
* the controller stage == the live ``impedance_controller`` node on bags recorded in-process
  (a closed loop with the sim bridge and observer, and hand-fed edge cases), alone and after
  the observer stage; stage parameters and the CLI.
"""

from __future__ import annotations

import filecmp
import itertools
import math
import os
import pathlib
from typing import Any, Callable, Dict, List, Sequence

import numpy as np
import pytest

from collab_joint_force import cdr
from collab_joint_force.replay.batch import read_runs, Rows, write_rows
from collab_joint_force.bag.metadata import qos_dict
from collab_joint_force.replay.reprocess import ObserverStage, reprocess, stage_params
from collab_joint_force.bag.storage import Bag, BagWriter
from collab_joint_force.replay.tool import main as tool_main
from collab_joint_force.cdr import decode_joint_state
from collab_joint_force.core.dynamics import SingleJoint
from conftest import ALL_ROSBAG2

T0 = 1_797_285_062_589_468_135
JS = 'sensor_msgs/msg/JointState'


# ====================================================================== CDR batches
def _rclpy_js(names: List[str], pos: Sequence[float], vel: Sequence[float],
              eff: Sequence[float], sec: int = 12, nsec: int = 345, frame: str = '') -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.header.frame_id = frame
    m.name, m.position, m.velocity, m.effort = list(names), list(pos), list(vel), list(eff)
    return bytes(serialize_message(m))


def test_batch_joint_state_decode_and_encode() -> None:
    rng = np.random.default_rng(0)
    msgs = [_rclpy_js(['a', 'bb'], rng.normal(size=2), rng.normal(size=2), [],
                      sec=int(s), nsec=int(ns), frame='base')
            for s, ns in zip(rng.integers(-5, 10 ** 9, 50), rng.integers(0, 10 ** 9, 50))]
    msgs[7] = _rclpy_js(['a', 'bx'], [1.0, 2.0], [3.0, 4.0], [], frame='base')   # other names
    msgs[9] = _rclpy_js(['a', 'bb'], [1.0, 2.0], [3.0, 4.0], [], frame='bass')   # other frame
    width = len(msgs[0])
    layout = cdr.joint_state_layout(msgs[0])
    rows = np.frombuffer(b''.join(m for m in msgs if len(m) == width),
                         dtype=np.uint8).reshape(-1, width)
    match, sec, nsec, arrays = cdr.decode_joint_states(rows, layout)
    assert match.tolist() == [i not in (7, 9) for i in range(50)]
    for i, m in enumerate(msgs):
        one = decode_joint_state(m)
        if match[i]:
            assert (sec[i], nsec[i]) == (one.header.stamp.sec, one.header.stamp.nanosec)
            for got, want in zip(arrays, (one.position, one.velocity, one.effort)):
                assert got[i].tolist() == list(want)
    assert cdr.joint_state_layout(b'\x01\x00' + msgs[0][2:]) is None     # big endian
    assert cdr.joint_state_layout(msgs[0][:30]) is None                  # truncated
    sec, nsec = np.array([0, 3, -2]), np.array([5, 999_999_999, 0])
    eff = rng.normal(size=(3, 2))
    eff[0, 0] = -0.0
    batch = cdr.encode_joint_states(sec, nsec, ['j1', 'j2'], effort=eff)
    assert batch == [cdr.encode_joint_state((s, n), ['j1', 'j2'], effort=e.tolist())
                     for s, n, e in zip(sec, nsec, eff)]
    assert cdr.encode_joint_states(sec[:0], nsec[:0], ['j1'], effort=eff[:0, :1]) == []
    batch = cdr.encode_joint_states(sec, nsec, ['j1'], position=eff[:, :1], velocity=eff[:, 1:])
    assert batch[1] == cdr.encode_joint_state((3, 999_999_999), ['j1'], [eff[1, 0]], [eff[1, 1]])


def test_float64_array_and_bool_decoders_match_rclpy() -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
    for data, dims in (([], []), ([1.5, -2.0, math.inf], []),
                       ([0.25] * 5, [MultiArrayDimension(label='xyz', size=5, stride=5),
                                     MultiArrayDimension(label='', size=1, stride=1)])):
        msg = Float64MultiArray(data=data)
        msg.layout.dim = dims
        msg.layout.data_offset = 3 if dims else 0
        raw = bytes(serialize_message(msg))
        assert cdr.decode_float64_array(raw).data == data
        assert cdr.decode_float64_array(cdr.encode_float64_array(data)).data == data
    with pytest.raises(ValueError):
        cdr.decode_float64_array(cdr.encode_float64_array([1.0, 2.0])[:-3])
    for v in (True, False):
        assert cdr.decode_bool(bytes(serialize_message(Bool(data=v)))) is v


# ====================================================================== reading and writing
def _mixed_bag(uri: pathlib.Path, n: int = 3000, seed: int = 0, **writer_kw: Any) -> None:
    """Three topics, ties in log_time, a topic that starts late, small chunks."""
    rng = np.random.default_rng(seed)
    w = BagWriter(str(uri), chunk_size=writer_kw.pop('chunk_size', 8192), **writer_kw)
    ids = [w.create_topic(t, JS if i < 2 else 'std_msgs/msg/Bool',
                          offered_qos_profiles=[qos_dict()])
           for i, t in enumerate(('/joint_states', '/external_torque', '/contact'))]
    t = T0
    for k in range(n):
        t += int(rng.choice([0, 1000, 1_000_000]))
        topic = int(rng.choice(3, p=[0.5, 0.4, 0.1])) if k > n // 3 else int(rng.choice(2))
        data = (cdr.encode_bool(bool(k % 2)) if topic == 2 else
                cdr.encode_joint_state(divmod(t, 10 ** 9), ['joint1'], [0.3], [0.0], [1.0 * k]))
        w.write(ids[topic], t, data, t - 5)
    w.close()


def _stream(bag: Bag, topics: List[str], fast: bool) -> List[tuple]:
    if not fast:
        return [(m.topic, m.log_time, m.publish_time, m.data) for m in bag.messages(topics)]
    out = []
    for rows in read_runs(bag, topics):
        assert rows.origin == list(range(len(rows)))
        out += list(zip(rows.topic, rows.log_time, rows.publish_time, rows.data))
    return out


def test_read_runs_equals_bag_messages(tmp_path: pathlib.Path) -> None:
    _mixed_bag(tmp_path / 'plain')
    _mixed_bag(tmp_path / 'split', max_bagfile_size=20000)
    for name in ('plain', 'split'):
        bag = Bag(str(tmp_path / name))
        for topics in (['/joint_states'], ['/contact', '/external_torque', '/joint_states'],
                       ['/contact'], []):
            assert _stream(bag, topics, True) == _stream(bag, topics, False), (name, topics)
    assert len(Bag(str(tmp_path / 'split')).files) > 3
    # log times going back across chunks (overlap), a truncated file, a bare file
    w = BagWriter(str(tmp_path / 'back'), chunk_size=2048)
    tid = w.create_topic('/joint_states', JS)
    for k in range(300):
        t = T0 + (k % 100) * 1000 + (k // 100) * 50_000 - (k // 37) * 90_000
        w.write(tid, t, cdr.encode_joint_state(divmod(t, 10 ** 9), ['joint1'], [0.1 * k]))
    w.close()
    cut = tmp_path / 'cut.mcap'
    full = (tmp_path / 'plain' / 'plain_0.mcap').read_bytes()
    cut.write_bytes(full[:len(full) // 2])
    for path in (tmp_path / 'back', cut, tmp_path / 'plain' / 'plain_0.mcap'):
        bag = Bag(str(path))
        topics = sorted(bag.topics)
        assert _stream(bag, topics, True) == _stream(bag, topics, False), path


def test_read_runs_on_real_rosbag2_bags(rosbag2: Callable) -> None:
    """rosbag2's own files (one zstd-compressed) read the fast way, identically."""
    root = rosbag2(*ALL_ROSBAG2)
    for name in ('talker', 'only_topics/only_topics.mcap', 'cdr_test',
                 'bag_with_topics_and_service_events'):
        bag = Bag(str(root / name))
        topics = sorted(bag.topics)
        assert _stream(bag, topics, True) == _stream(bag, topics, False), name


def test_write_rows_writes_the_same_file_as_write(tmp_path: pathlib.Path) -> None:
    _mixed_bag(tmp_path / 'src', n=4000, seed=2)
    bag = Bag(str(tmp_path / 'src'))
    topics = sorted(bag.topics)
    for chunk_size in (1500, 8192, 786432):
        files = []
        for fast in (True, False):
            out = tmp_path / ('fast' if fast else 'slow') / str(chunk_size)
            w = BagWriter(str(out), chunk_size=chunk_size, fsync=False)
            ids = {t: w.create_topic(t, bag.topics[t].type) for t in topics}
            for rows in read_runs(bag, topics):
                if fast:
                    write_rows(w, ids, rows)
                else:
                    for m in zip(rows.topic, rows.log_time, rows.data, rows.publish_time):
                        w.write(ids[m[0]], *m[1:])
            w.close()
            files.append(out)
        for f in sorted(os.listdir(files[0])):
            assert filecmp.cmp(files[0] / f, files[1] / f, shallow=False), (chunk_size, f)
    rows = Rows(['/a', '/b', '/a'], [3, 1, 2], [3, 1, 2], [2, 0, 0], [b'x', b'y', b'z'])
    assert rows.by_origin().data == [b'y', b'z', b'x']


# ====================================================================== reprocess: fast == slow
def _messy_joint_states(uri: pathlib.Path, n: int = 3000) -> None:
    """Joint states a real bag may hold: noise, contact, and every kind of bad message; and
    the controller's expected_torque after most of them (some bad, some missing: stale)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    rng = np.random.default_rng(5)
    w = BagWriter(str(uri), chunk_size=16384)
    tid = w.create_topic('/joint_states', JS, offered_qos_profiles=[qos_dict()])
    eid = w.create_topic('/expected_torque', JS, offered_qos_profiles=[qos_dict()])
    g = float(SingleJoint().gravity(0.3))
    t = T0
    for k in range(n):
        t += 2_000_000 if k % 500 else 80_000_000          # gaps: resets
        stamp = divmod(t - (4_000_000 if k % 97 == 0 else 0), 10 ** 9)   # stamps back: held
        ext = 1.5 if (k // 300) % 2 else 0.0
        pos, vel, eff = [0.3], [0.0], [g - ext + 0.02 * rng.standard_normal()]
        names = ['joint1']
        kind = k % 53
        if kind == 1:
            eff = [math.nan]
        elif kind == 2:
            names = ['other']
        elif kind == 3:
            names, pos, vel, eff = ['x', 'joint1'], [9.0, 0.3], [9.0, 0.0], [9.0, eff[0]]
        elif kind == 4:
            vel = []
        elif kind == 5:
            pos = [5e3]                                        # absurd
        if kind == 6:
            m = JointState(name=names, position=pos, velocity=vel, effort=eff)
            m.header.stamp.sec, m.header.stamp.nanosec = stamp
            data = bytes(serialize_message(m))                  # rclpy's padding
        elif kind == 7:
            data = b'\x00\x01\x00\x00\x01\x02'                  # garbage
        else:
            data = cdr.encode_joint_state(stamp, names, pos, vel, eff,
                                          frame_id='base' if kind == 8 else '')
        w.write(tid, t, data)
        if 1000 <= k < 1400:
            continue                                           # the controller is gone
        expected = [-ext if k % 600 < 450 else -2.0 * ext]     # sometimes more than expected
        e_names = ['joint1']
        if k % 41 == 1:
            expected = [math.inf]
        elif k % 41 == 2:
            e_names = ['other']
        w.write(eid, t + 100_000, data if k % 41 == 3 else cdr.encode_joint_state(
            stamp, e_names, effort=expected))
    w.close()


@pytest.mark.parametrize('params', [{}, {'Ka': 4000.0, 'Kb': 0.035, 'bias_time_constant': 1.0,
                                         'contact_rate': 50.0}])
def test_fast_reprocess_writes_what_message_by_message_writes(tmp_path: pathlib.Path,
                                                              params: Dict[str, Any]) -> None:
    _messy_joint_states(tmp_path / 'in')
    reps = []
    for fast in (True, False):
        out = tmp_path / ('fast' if fast else 'slow') / 'out'
        reps.append(reprocess(str(tmp_path / 'in'), str(out), params, batch=fast))
    assert reps[0].stages == reps[1].stages and reps[0].outputs == reps[1].outputs
    st = reps[0].stages['observer']
    assert st['rejected'] > 100 and st['held'] > 10 and st['resets'] > 3
    for f in ('out_0.mcap', 'metadata.yaml'):
        assert filecmp.cmp(tmp_path / 'fast' / 'out' / f, tmp_path / 'slow' / 'out' / f,
                           shallow=False)
    assert reps[0].outputs['/contact'] > 20
    assert reps[0].outputs['/collision'] > 20
    assert st['expectations'] > 1000 and st['expected_rejected'] > 50


def test_recomputed_estimates_take_the_live_places(tmp_path: pathlib.Path) -> None:
    """observer + controller: each recomputed estimate goes where the live one with its stamp
    is (after the desired force that came before it); a skipped live stamp, a live estimate
    logged before its joint state and a missing last one are placed the same way fast and
    message by message."""
    rng = np.random.default_rng(9)
    w = BagWriter(str(tmp_path / 'in'), chunk_size=4096)
    js = w.create_topic('/joint_states', JS)
    et = w.create_topic('/external_torque', JS)
    fd = w.create_topic('/desired_force', 'std_msgs/msg/Float64MultiArray')
    g = float(SingleJoint().gravity(0.3))
    live = {}
    n = 800
    for k in range(n):
        t = T0 + k * 2_000_000
        stamp = divmod(t, 10 ** 9)
        w.write(js, t, cdr.encode_joint_state(stamp, ['joint1'], [0.3], [0.0],
                                              [g - (1.0 if k > 200 else 0.0)]))
        if k % 10 == 3:
            w.write(fd, t + 100, cdr.encode_float64_array([1.0 + 0.1 * (k // 100)]))
        if k % 37 != 5 and k != n - 1:
            when = t + 300 if k != 400 else t + 2_000_100      # one logged after the next js
            live[t] = when
            w.write(et, when, cdr.encode_joint_state(stamp, ['joint1'],
                                                     effort=[rng.normal()]))
    w.close()
    outs = []
    for fast in (True, False):
        out = tmp_path / ('fast' if fast else 'slow') / 'out'
        rep = reprocess(str(tmp_path / 'in'), str(out), {}, ['observer', 'controller'],
                        batch=fast)
        assert rep.inputs == n + len(range(3, n, 10))            # live estimates not counted
        outs.append(out)
    for f in ('out_0.mcap', 'metadata.yaml'):
        assert filecmp.cmp(outs[0] / f, outs[1] / f, shallow=False)
    got = {}
    for m in Bag(str(outs[0])).messages(['/external_torque']):
        st = decode_joint_state(m.data).header.stamp
        got[st.sec * 10 ** 9 + st.nanosec] = m.log_time
    assert len(got) == n
    assert all(got[t] == when for t, when in live.items())
    assert got[T0 + 5 * 2_000_000] == live[T0 + 6 * 2_000_000]   # skipped: the next live one
    assert got[T0 + (n - 1) * 2_000_000] == T0 + (n - 1) * 2_000_000   # none: its own time
    cmds = _messages(outs[0], '/position_command')
    assert len(cmds) == n               # one command per (joint state, estimate) pair


# ====================================================================== parameters and CLI
def test_stage_parameters_and_cli(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture
                                  ) -> None:
    both = ['observer', 'controller']
    assert stage_params({'Ka': 3.0, 'M': 1.5, 'link_length': 0.3}, both) == \
        [{'Ka': 3.0, 'link_length': 0.3}, {'M': 1.5, 'link_length': 0.3}]
    assert stage_params({'impedance_controller.M': 2.0, 'observer.Ka': 1.0,
                         'controller.B': 40.0}, ['observer']) == [{'Ka': 1.0}]
    for bad in ({'nosuch': 1}, {'robot.M': 1}, {'M': 1.5}):
        with pytest.raises(ValueError):
            stage_params(bad, ['observer'])
    _messy_joint_states(tmp_path / 'in', n=400)
    stage = ObserverStage()                       # a run with nothing valid in it
    out = stage.process_rows(Rows(['/joint_states'] * 2, [1, 2], [1, 2], [0, 1],
                                  [cdr.encode_joint_state((1, 0), ['x'], [0.1], [0.0], [1.0]),
                                   b'\x00\x01\x00\x00\x01']))
    assert len(out) == 0 and stage.summary()['rejected'] == 2
    with pytest.raises(ValueError, match='unknown parameter M'):
        reprocess(str(tmp_path / 'in'), str(tmp_path / 'x'), {'observer.M': 1.0})
    assert not (tmp_path / 'x').exists()
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters: {use_sim_time: true, expected_period: 0.002}\n'
                      'observer:\n  ros__parameters: {Ka: 3000.0, use_sim_time: true}\n'
                      'impedance_controller:\n  ros__parameters: {M: 1.5, Kv: 5000.0}\n')
    assert tool_main(['reprocess', str(tmp_path / 'in'), str(tmp_path / 'o1'), '--stages',
                      'observer', 'controller', '--params-file', str(params), '-p',
                      'impedance_controller.B:=40.0', '--json']) == 0
    out = capsys.readouterr().out
    assert '"/position_command"' in out and '"controller"' in out
    assert tool_main(['reprocess', str(tmp_path / 'in'), str(tmp_path / 'o2'), '--stages',
                      'controller', '-p', 'observer.Ka:=2.0', '-p', 'B:=1e9']) == 2
    assert 'B' in capsys.readouterr().err and not (tmp_path / 'o2').exists()
    assert tool_main(['reprocess', str(tmp_path / 'in'), str(tmp_path / 'o3'), '--stages',
                      'planner']) == 2


# ====================================================================== controller == live node
def _params(**kw: object) -> list:
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in kw.items()]


_N = itertools.count()
CONTROLLER_TOPICS = ['joint_states', 'external_torque', 'contact', 'desired_force',
                     'reference_position', 'position_command', 'impedance_controller/status']


def _sim_recorder(context: object, executor: object, ns: str, uri: pathlib.Path,
                  topics: List[str], publishers: int, nodes: Sequence[Any]) -> Any:
    """A recorder on simulated time, subscribed to every topic (drives /clock until then).

    ``nodes`` join the executor first, so every clock is set before the test's messages (the
    first /clock event after ``add_node`` can come after other events)."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from collab_joint_force import qos
    from collab_joint_force.nodes.recorder import RecorderNode
    from conftest import spin_until
    rec = RecorderNode(namespace=ns, context=context, parameter_overrides=_params(
        uri=str(uri), topics=topics, use_sim_time=True))
    ticker = Node('clock_seed', namespace=ns, context=context)
    clock = ticker.create_publisher(Clock, '/clock', qos.CLOCK)
    msg = Clock()
    msg.clock.nanosec = 1000                  # sim time must be > 0 before rosbag2 subscribes
    for n in [rec, ticker, *nodes]:
        executor.add_node(n)
    want = {f'{ns}/{t}' for t in topics}

    def ready() -> bool:
        clock.publish(msg)
        return len(set(rec.subscriptions_by_topic) & want) >= publishers
    assert spin_until(executor, ready, 15.0), sorted(rec.subscriptions_by_topic)
    return rec, ticker, clock


def _messages(bag: pathlib.Path, topic: str) -> List[bytes]:
    return [m.data for m in Bag(str(bag)).messages([topic])]


def _offline_equals_live(live: pathlib.Path, tmp: pathlib.Path, ns: str,
                         params: Dict[str, Any], chains: Sequence[Sequence[str]]) -> None:
    outputs = ('position_command', 'impedance_controller/status')
    want = {t: _messages(live, f'{ns}/{t}') for t in outputs}
    assert len(want['position_command']) > 50
    for i, stages in enumerate(chains):
        for fast in (True, False):
            out = tmp / f'offline_{i}_{fast}'
            rep = reprocess(str(live), str(out), params, stages, namespace=ns, batch=fast)
            for topic, live_msgs in want.items():
                got = _messages(out, f'{ns}/{topic}')
                assert got == live_msgs, (stages, fast, topic, len(got), len(live_msgs))
            assert rep.stages['controller']['cycles'] > 50


def test_controller_stage_equals_the_live_closed_loop(context: object, executor: object,
                                                      closed_loop: Any,
                                                      tmp_path: pathlib.Path) -> None:
    """Bridge (lockstep) + observer + controller recorded in-process, desired force lost
    for a while (timeout): offline commands and status == live, byte for byte; the observer
    stage's collision (the detector against the recorded expected_torque) == live."""
    from conftest import spin_until
    ns = f'/reprocess_{os.getpid()}_{next(_N)}'
    ctl_params = dict(Kv=2000.0, desired_force_timeout=0.1)
    obs_params = dict(collision_threshold=0.08)
    push = '{type: steps, times: [0.1, 0.2], values: [-1.0, 0.0], initial: 0.0}'   # a hand
    loop = closed_loop(namespace=ns, controller=ctl_params, observer=obs_params, spin=False,
                       bridge=dict(disturbance=push))
    topics = CONTROLLER_TOPICS + ['expected_torque', 'collision']
    rec, *_ = _sim_recorder(context, executor, ns, tmp_path / 'live', topics, len(topics),
                            (loop.obs, loop.ctl, loop.driver))
    assert spin_until(executor, lambda: loop.bridge.js_pub.get_subscription_count() >= 3, 5.0)
    loop.start()                       # starts stepping once everything listens
    loop.drive(2.0, lambda t: None if 1.2 < t < 1.5 else (2.9 if t > 0.3 else 0.0),
               lambda t: min(0.01 * t, 0.03), timeout=90.0)
    loop.stop()
    spin_until(executor, lambda: False, 0.3)
    rec.close()
    status = [decode_joint_state(d) for d in
              _messages(tmp_path / 'live', f'{ns}/impedance_controller/status')]
    fd_eff = [s.position[2] for s in status if 1.35 < s.header.stamp.nanosec * 1e-9 +
              s.header.stamp.sec < 1.5]
    assert fd_eff and min(fd_eff) < 1.0          # the timeout replaced Fd by zero
    params = {**{f'impedance_controller.{k}': v for k, v in ctl_params.items()},
              **{f'observer.{k}': v for k, v in obs_params.items()}}
    _offline_equals_live(tmp_path / 'live', tmp_path, ns, params,
                         (['controller'], ['observer', 'controller']))
    live = _changes(_messages(tmp_path / 'live', f'{ns}/collision'))
    assert len(live) >= 2 and decode_joint_state(live[0]).position[0] == 1.0
    for fast in (True, False):
        reprocess(str(tmp_path / 'live'), str(tmp_path / f'col_{fast}'), params, ['observer'],
                  namespace=ns, batch=fast)
        got = _messages(tmp_path / f'col_{fast}', f'{ns}/collision')
        assert _changes(got) == live, fast


def _changes(collision: List[bytes]) -> List[bytes]:
    """The ``collision`` messages published on a change of the flags (the node's rate
    messages in between repeat the last values on its steady timer: wall time, which a
    lockstep run does not follow, and the replay's are in bag time)."""
    out, last = [], None
    for d in collision:
        v = decode_joint_state(d)
        active = v.position[0::4]
        if active != last:
            out.append(d)
        last = active
    return out


def test_controller_stage_follows_the_node_rules(context: object, executor: object,
                                                 tmp_path: pathlib.Path) -> None:
    """Hand-fed edge cases (stale estimates and resume, refused / clamped desired forces and
    references, bad estimates, a repeated stamp, Fd timeout) give the live commands."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool, Float64MultiArray
    from collab_joint_force import qos
    from collab_joint_force.conversions import fill_joint_state
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    from conftest import spin_until
    ns = f'/reprocess_{os.getpid()}_{next(_N)}'
    ctl_params = dict(watchdog_timeout=0.01, resume_settle=0.02, desired_force_timeout=0.05,
                      fd_max=5.0)
    ctl = ImpedanceControllerNode(namespace=ns, context=context, parameter_overrides=_params(
        use_sim_time=True, **ctl_params))
    feed = Node('feed', namespace=ns, context=context)
    pubs = {'joint_states': feed.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB),
            'external_torque': feed.create_publisher(JointState, 'external_torque',
                                                     qos.CONTROL_PUB),
            'contact': feed.create_publisher(Bool, 'contact', qos.STATE),
            'desired_force': feed.create_publisher(Float64MultiArray, 'desired_force',
                                                   qos.CONTROL_PUB),
            'reference_position': feed.create_publisher(Float64MultiArray,
                                                        'reference_position',
                                                        qos.CONTROL_PUB)}
    rec, ticker, clock = _sim_recorder(context, executor, ns, tmp_path / 'live',
                                       CONTROLLER_TOPICS, 7, (ctl, feed))
    assert spin_until(executor, lambda: all(p.get_subscription_count() >= 2
                                            for p in pubs.values()), 5.0)
    fds = {5: [2.0], 50: [-1.0], 60: [9.0], 70: [math.nan], 75: [1.0, 2.0], 80: [2.5]}
    refs = {3: [0.31], 90: [7.0], 95: [0.32]}
    for k in range(160):
        t = 1.0 + 0.002 * k
        msgs: Dict[str, Any] = {}
        if k in (0, 40):
            msgs['contact'] = Bool(data=k == 40)
        if k in fds or (k < 100 and k % 7 == 0):
            msgs['desired_force'] = Float64MultiArray(data=fds.get(k, [2.5]))
        if k in refs:
            msgs['reference_position'] = Float64MultiArray(data=refs[k])
        stamp = t - 0.002 if k == 120 else t                    # a repeated stamp
        tau = -0.2 - 0.02 * max(0, k - 40)
        msgs['joint_states'] = fill_joint_state(JointState(), stamp, ['joint1'],
                                                [0.3 + 1e-5 * k], [0.0], [0.0])
        if not 20 <= k < 30:                                    # estimates lost: hold
            names = ['wrong'] if k == 110 else ['joint1']
            msgs['external_torque'] = fill_joint_state(
                JointState(), stamp, names, effort=[math.nan if k == 105 else tau])
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(int(round(t * 1e9)), 10 ** 9)
        clock.publish(c)
        before = dict(rec.counts)
        for topic, m in msgs.items():
            pubs[topic].publish(m)
        assert spin_until(executor, lambda: all(
            rec.counts[f'{ns}/{tp}'] > before[f'{ns}/{tp}'] for tp in msgs), 5.0), k
        spin_until(executor, lambda: False, 0.01)               # the controller's turn
    spin_until(executor, lambda: False, 0.2)
    rec.close()
    assert ctl.holds > 5 and ctl._bad.count >= 6
    _offline_equals_live(tmp_path / 'live', tmp_path, ns,
                         {f'impedance_controller.{k}': v for k, v in ctl_params.items()},
                         (['controller'],))
    for n in (ctl, feed, ticker):
        n.destroy_node()
