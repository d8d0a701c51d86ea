"""Bag files without ROS: layout, schema text, metadata.yaml v9, QoS, split, recover, reprocess.

The format is ``docs/bags.md``; the real rosbag2 bags are the team's fixtures
(``rosbag2`` fixture of conftest.py: skipped without ../shared, failing when CI is set).
"""

from __future__ import annotations

import os
import pathlib
import shutil
from typing import Callable, List, Tuple

import numpy as np
import pytest
import yaml

from collab_joint_force.bag import msgdefs
from collab_joint_force import cdr
from collab_joint_force.bag.mcap_io import McapFileWriter, read_summary, scan, ScanResult
from collab_joint_force.bag.metadata import (adapt_offer_to_recorded_offers,
                                             adapt_request_to_offers, check_v9, INT64_MAX,
                                             parse_metadata, parse_qos, qos_dict, qos_yaml)
from collab_joint_force.bag.storage import Bag, BagError, BagWriter
from collab_joint_force.replay.tool import main as tool_main
from collab_joint_force.cdr import decode_joint_state

T0 = 1_797_285_062_589_468_135
FIXTURES = ('bag_with_topics_and_service_events', 'cdr_test', 'only_topics', 'talker')
QOS_TEXT = """- history: unknown
  depth: 0
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def _fixture_file(root: pathlib.Path, name: str) -> pathlib.Path:
    return sorted((root / name).glob('*.mcap'))[0]


def _sections(text: str) -> Tuple[str, dict]:
    parts = text.split('\n' + '=' * 80 + '\n')
    deps = {}
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        deps[head.split(': ', 1)[1]] = body
    return parts[0], deps


# ------------------------------------------------------------------------------ schema text
def test_schema_algorithm_reproduces_rosbag2_fixtures(rosbag2: Callable) -> None:
    """Fed the .msg/.srv texts a rosbag2 bag embeds, we rebuild its schema byte for byte."""
    from mcap.reader import make_reader
    names = ('cdr_test', 'only_topics', 'bag_with_topics_and_service_events')
    bags = rosbag2(*names)
    checked = 0
    for name in names:
        with open(_fixture_file(bags, name), 'rb') as f:
            schemas = make_reader(f).get_summary().schemas.values()
        for s in schemas:
            root, deps = _sections(s.data.decode())

            def read(pkg: str, ns: str, typ: str, ext: str, root=root, deps=deps,
                     s=s) -> str:
                if f'{pkg}/{ns}/{typ}' == s.name or (ns == 'srv' and ext == '.srv'):
                    return root
                if f'{pkg}/{typ}' in deps:
                    return deps[f'{pkg}/{typ}']
                raise msgdefs.DefinitionNotFound(f'{pkg}/{typ}')
            assert msgdefs.full_text(s.name, 'msg', read).encode() == s.data, s.name
            checked += 1
    assert checked >= 8


def test_schema_text_of_installed_types_matches_fixtures(rosbag2: Callable) -> None:
    """Same sections, same order; each section is the installed file (versions may differ)."""
    from mcap.reader import make_reader
    bags = rosbag2('only_topics', 'talker')
    with open(_fixture_file(bags, 'only_topics'), 'rb') as f:
        summary = make_reader(f).get_summary()
    by_name = {s.name: s for s in summary.schemas.values()}
    for type_name in ('rcl_interfaces/msg/ParameterEvent', 'rcl_interfaces/msg/Log'):
        encoding, data = msgdefs.definition(type_name)
        assert encoding == 'ros2msg'
        ours_root, ours = _sections(data.decode())
        theirs_root, theirs = _sections(by_name[type_name].data.decode())
        assert list(ours) == list(theirs), type_name
        assert ours_root == msgdefs.read_installed('rcl_interfaces', 'msg',
                                                   type_name.split('/')[-1], '.msg')
        for dep, text in ours.items():
            pkg, typ = dep.split('/')
            assert text == msgdefs.read_installed(pkg, 'msg', typ, '.msg'), dep
        hashes = {c.topic: c.metadata['topic_type_hash'] for c in summary.channels.values()}
        topic = '/parameter_events' if 'Parameter' in type_name else '/rosout'
        assert msgdefs.type_hash(type_name) == hashes[topic]
    with open(_fixture_file(bags, 'talker'), 'rb') as f:
        talker = {s.name: s for s in make_reader(f).get_summary().schemas.values()}
    assert msgdefs.definition('std_msgs/msg/String') == ('ros2msg',
                                                         talker['std_msgs/msg/String'].data)


def test_schema_text_of_package_types_and_fallbacks(monkeypatch: pytest.MonkeyPatch) -> None:
    for type_name in ('sensor_msgs/msg/JointState', 'std_msgs/msg/Float64MultiArray',
                      'std_msgs/msg/Bool', 'diagnostic_msgs/msg/DiagnosticArray',
                      'rosgraph_msgs/msg/Clock'):
        encoding, data = msgdefs.definition(type_name)
        text = data.decode()
        assert encoding == 'ros2msg' and '/msg/' not in text.split('\n')[0], type_name
        assert 'MSG: ' + '/msg/' not in text and msgdefs.type_hash(type_name).startswith(
            'RIHS01_')
    _, deps = _sections(msgdefs.definition('sensor_msgs/msg/JointState')[1].decode())
    assert list(deps) == ['std_msgs/Header', 'builtin_interfaces/Time']
    assert msgdefs.definition('not a type') == ('unknown', b'')
    assert msgdefs.definition('no_such_msgs/msg/X') == ('', b'')
    assert msgdefs.definition('std_srvs/srv/SetBool_Event')[1].decode().count('---') == 1
    # no ament prefix at all: the msg_defs/ copy still gives the same text
    want = msgdefs.definition('sensor_msgs/msg/JointState')
    msgdefs.definition.cache_clear()
    monkeypatch.setenv('AMENT_PREFIX_PATH', '')
    monkeypatch.setattr(msgdefs.sys, 'prefix', '/nonexistent')
    try:
        assert msgdefs.definition('sensor_msgs/msg/JointState') == want
    finally:
        msgdefs.definition.cache_clear()


# ------------------------------------------------------------------------------ QoS, metadata
def test_qos_serialization_and_adaptation() -> None:
    assert qos_yaml([qos_dict()]) == QOS_TEXT and qos_yaml([]) == '[]'
    old = QOS_TEXT.replace('unknown', '3').replace('reliable', '1').replace(
        'volatile', '2').replace('automatic', '1')
    assert parse_qos(old) == parse_qos(QOS_TEXT) == [qos_dict()]
    foxy = QOS_TEXT.replace('9223372036\n    nsec: 854775807', '2147483647\n    nsec: 4294967295')
    assert parse_qos(foxy) == [qos_dict()]
    be = qos_dict(reliability='best_effort')
    tl = qos_dict(durability='transient_local')
    assert adapt_request_to_offers([qos_dict(), be]) == {'reliability': 'best_effort',
                                                         'durability': 'volatile'}
    assert adapt_request_to_offers([tl, tl])['durability'] == 'transient_local'
    assert adapt_request_to_offers([tl, qos_dict()])['durability'] == 'volatile'
    played = adapt_offer_to_recorded_offers([be, be])
    assert (played['history'], played['depth'], played['reliability']) == ('keep_last', 10,
                                                                           'best_effort')
    assert adapt_offer_to_recorded_offers([be, tl])['reliability'] == 'reliable'


def test_fixture_metadata_parses(rosbag2: Callable) -> None:
    root = rosbag2(*FIXTURES)
    for name in FIXTURES:
        bag = Bag(str(root / name / (
            'only_topics.mcap' if name == 'only_topics' else '')))
        assert bag.metadata.message_count == sum(t.message_count for t in bag.topics.values())
        assert len(list(bag.messages())) == bag.metadata.message_count, name


# ------------------------------------------------------------------------------ writing
def _cdr_messages(n: int, period_ns: int = 1_000_000) -> List[Tuple[str, int, bytes]]:
    out = []
    for i in range(n):
        t = T0 + i * period_ns
        out.append(('/joint_states', t, cdr.encode_joint_state(
            divmod(t, 10 ** 9), ['joint1'], [0.001 * i], [0.1], [2.0 + i])))
        if i % 10 == 0:
            out.append(('/contact', t + 1, cdr.encode_bool(bool(i % 20))))
    return out


def _record(uri: pathlib.Path, msgs, **kw) -> BagWriter:
    w = BagWriter(str(uri), **kw)
    ids = {'/joint_states': w.create_topic('/joint_states', 'sensor_msgs/msg/JointState',
                                           offered_qos_profiles=[qos_dict()]),
           '/contact': w.create_topic('/contact', 'std_msgs/msg/Bool', offered_qos_profiles=[
               qos_dict(), qos_dict(reliability='best_effort')]),
           '/unused': w.create_topic('/unused', 'std_msgs/msg/Float64MultiArray')}
    for topic, t, data in msgs:
        w.write(ids[topic], t, data)
    return w


def test_round_trip_layout_and_three_readers(tmp_path: pathlib.Path) -> None:
    from mcap.reader import make_reader
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    msgs = _cdr_messages(3000)
    _record(tmp_path / 'rt', msgs, chunk_size=65536).close()
    path = tmp_path / 'rt' / 'rt_0.mcap'
    assert sorted(os.listdir(tmp_path / 'rt')) == ['metadata.yaml', 'rt_0.mcap']
    raw = path.read_bytes()
    assert raw[:8] == raw[-8:] == b'\x89MCAP0\r\n'
    records = list(StreamReader(open(path, 'rb'), emit_chunks=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) > 3 and all(c.compression == '' and c.uncompressed_crc == 0
                                   for c in chunks)
    assert any(isinstance(r, MessageIndex) for r in records)
    with open(path, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        s = reader.get_summary()
        assert sorted(x.name for x in s.schemas.values()) == [
            'sensor_msgs/msg/JointState', 'std_msgs/msg/Bool', 'std_msgs/msg/Float64MultiArray']
        assert all(x.encoding == 'ros2msg' for x in s.schemas.values())
        assert all(set(c.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
                   and c.message_encoding == 'cdr' and c.schema_id for c in s.channels.values())
        assert s.statistics.message_count == len(msgs)
        assert (s.statistics.channel_count, s.statistics.schema_count) == (2, 2)  # lazily
        assert all(ci.message_index_length > 0 for ci in s.chunk_indexes)
        metas = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        seen = [(m.log_time, m.sequence) for _, _, m in reader.iter_messages(
            log_time_order=True)]
    assert len(metas) == 2 and all(set(m.metadata) == {'serialized_metadata'} for m in metas)
    initial = parse_metadata(metas[0].metadata['serialized_metadata'])
    assert (initial.starting_time, initial.message_count, initial.topics) == (INT64_MAX, 0, [])
    doc = yaml.safe_load((tmp_path / 'rt' / 'metadata.yaml').read_text())
    assert check_v9(doc) == [] and doc['rosbag2_bagfile_information']['version'] == 9
    assert yaml.safe_load(metas[1].metadata['serialized_metadata']) == doc[
        'rosbag2_bagfile_information']
    md = parse_metadata(doc)
    assert md.message_count == len(msgs) == sum(t.message_count for t in md.topics)
    assert md.starting_time == T0 and md.duration == max(t for _, t, _ in msgs) - T0
    assert {t.name: t.message_count for t in md.topics} == {
        '/joint_states': 3000, '/contact': 300, '/unused': 0}
    for c in s.channels.values():
        assert parse_qos(c.metadata['offered_qos_profiles']) == next(
            t.offered_qos_profiles for t in md.topics if t.name == c.topic)
    assert all(seq == 0 for _, seq in seen) and [t for t, _ in seen] == sorted(t for _, t, _ in
                                                                               msgs)
    # rosbags on the directory and on the bare file: every message, deserialized
    for target in (tmp_path / 'rt', path):
        with AnyReader([target]) as r:
            got = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
            for c, _, d in r.messages():
                r.deserialize(d, c.msgtype)
        assert sorted(got) == sorted(msgs), target
    with open(path, 'rb') as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()])
                       .iter_decoded_messages())
    assert len(decoded) == len(msgs)
    efforts = [d.decoded_message.effort[0] for d in decoded if d.channel.topic == '/joint_states']
    assert efforts == [2.0 + i for i in range(3000)]
    assert sorted((m.topic, m.log_time, m.data) for m in Bag(str(tmp_path / 'rt')).messages()
                  ) == sorted(msgs)


def test_existing_bag_directory_is_refused(tmp_path: pathlib.Path) -> None:
    (tmp_path / 'b').mkdir()
    with pytest.raises(FileExistsError, match='already exists'):
        BagWriter(str(tmp_path / 'b'))


def test_split_by_size_and_duration(tmp_path: pathlib.Path) -> None:
    from rosbags.highlevel import AnyReader
    msgs = _cdr_messages(4000)
    md = _record(tmp_path / 'bysize', msgs, max_bagfile_size=100_000,
                 chunk_size=16384).close()
    assert len(md.files) >= 3
    md2 = _record(tmp_path / 'bytime', msgs, max_bagfile_duration=1_000_000_000).close()
    assert len(md2.files) == 4
    for name, meta in (('bysize', md), ('bytime', md2)):
        d = tmp_path / name
        assert sorted(p.name for p in d.glob('*.mcap')) == sorted(meta.relative_file_paths)
        assert meta.relative_file_paths[1] == f'{name}_1.mcap'
        for f in meta.files:
            s = read_summary(str(d / f.path))
            assert s.complete and s.indexed and s.statistics.message_count == f.message_count
            assert len(s.channels) == 3 and s.header.profile == 'ros2'
            assert [m.name for m in s.metadata] == ['rosbag2', 'rosbag2']
            assert f.starting_time == s.statistics.message_start_time
        assert sum(f.message_count for f in meta.files) == len(msgs)
        if name == 'bytime':
            assert all(f.duration <= 1_000_000_000 for f in meta.files)
        with AnyReader([d]) as r:
            assert sorted((c.topic, t, bytes(x)) for c, t, x in r.messages()) == sorted(msgs)
        assert [m.log_time for m in Bag(str(d)).messages()] == sorted(t for _, t, _ in msgs)


def _crashed_bag(tmp_path: pathlib.Path, n: int) -> Tuple[pathlib.Path, BagWriter, list]:
    """A bag whose recorder 'died': files as on disk, never closed."""
    msgs = _cdr_messages(n)
    w = _record(tmp_path / 'crash', msgs, chunk_size=32768)
    return tmp_path / 'crash', w, msgs


def test_recover_after_crash_and_truncation(tmp_path: pathlib.Path) -> None:
    d, w, msgs = _crashed_bag(tmp_path, 3000)
    on_disk = w.writer.message_count - w.writer._chunk_msgs     # closed chunks only
    path = d / 'crash_0.mcap'
    assert not (d / 'metadata.yaml').exists()
    with pytest.raises(BagError, match='no metadata.yaml'):
        Bag(str(d))
    # the bare file still plays what is whole
    assert len(list(Bag(str(path)).messages())) == on_disk
    size = path.stat().st_size
    with open(path, 'r+b') as f:                   # cut into the last chunk, as a power cut
        f.truncate(size - 5000)
    res = ScanResult()
    salvaged = len(list(scan(str(path), res)))
    assert res.truncated and res.salvaged_partial_chunk and 0 < salvaged < on_disk
    assert tool_main(['recover', str(d)]) == 0
    assert (d / 'crash_0.mcap.orig').exists()
    bag = Bag(str(d))
    got = [(m.topic, m.log_time, m.data) for m in bag.messages()]
    assert got == sorted(msgs, key=lambda m: m[1])[:len(got)] and len(got) == salvaged
    s = read_summary(str(path))
    assert s.complete and s.indexed and bag.metadata.message_count == len(got)
    assert check_v9(yaml.safe_load((d / 'metadata.yaml').read_text())) == []
    w.writer.abandon()


def test_flush_policy_bounds_the_loss(tmp_path: pathlib.Path) -> None:
    """A chunk older than flush_period is on disk after tick(): what SIGKILL can lose."""
    w = McapFileWriter(str(tmp_path / 'f.mcap'), flush_period=0.2)
    cid = w.add_channel('/x', w.add_schema('std_msgs/msg/Bool', 'ros2msg', b'bool data\n'))
    w.write(cid, T0, cdr.encode_bool(True))
    assert not w.tick() and len(list(scan(str(tmp_path / 'f.mcap')))) == 0
    assert w.tick(now=w._chunk_opened + 0.21)
    assert len(list(scan(str(tmp_path / 'f.mcap')))) == 1
    w.finish()


def test_bad_inputs_give_one_line_naming_the_file(tmp_path: pathlib.Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    (tmp_path / 'empty.mcap').write_bytes(b'')
    (tmp_path / 'text.mcap').write_text('hello world')
    (tmp_path / 'short.mcap').write_bytes(b'\x89MC')
    (tmp_path / 'notabag').mkdir()
    cases = {'empty.mcap': 'empty', 'text.mcap': 'not an MCAP', 'short.mcap': 'not an MCAP',
             'notabag': 'not a bag directory', 'missing': 'no such file'}
    for name, why in cases.items():
        target = str(tmp_path / name)
        with pytest.raises(BagError, match=why):
            Bag(target)
        assert tool_main(['info', target]) == 2
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and target in err and why in err, err
    assert tool_main(['recover', str(tmp_path / 'text.mcap')]) == 2
    assert 'not an MCAP' in capsys.readouterr().err


def test_info_on_fixtures(rosbag2: Callable, capsys: pytest.CaptureFixture) -> None:
    assert tool_main(['info', str(rosbag2('talker') / 'talker'), '--ros-args']) == 0
    out = capsys.readouterr().out
    assert 'Messages:          20' in out and 'std_msgs/msg/String' in out


# ------------------------------------------------------------------------------ CDR, offline
def test_cdr_encoders_match_rosbags() -> None:
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    js, hd, tm = (ts.types[t] for t in ('sensor_msgs/msg/JointState', 'std_msgs/msg/Header',
                                        'builtin_interfaces/msg/Time'))
    cases = ((['j'], [1.0], [], ''), (['a', 'bb'], [1.0, 2.0], [3.0, 4.0], 'base'))
    for names, pos, eff, frame in cases:
        ref = bytes(ts.serialize_cdr(js(hd(tm(5, 7), frame), names, np.array(pos),
                                        np.array([]), np.array(eff)),
                                     'sensor_msgs/msg/JointState'))
        assert cdr.encode_joint_state((5, 7), names, pos, [], eff, frame) == ref
        view = decode_joint_state(ref)
        assert (view.name, list(view.position), list(view.effort),
                view.header.frame_id) == (names, pos, eff, frame)
    assert cdr.encode_bool(True) == bytes(ts.serialize_cdr(ts.types['std_msgs/msg/Bool'](True),
                                                           'std_msgs/msg/Bool'))


def _joint_states_bag(uri: pathlib.Path, n: int = 2000) -> list:
    """A bag of joint states of a link held still, with an external torque step."""
    from collab_joint_force.core.dynamics import SingleJoint
    w = BagWriter(str(uri))
    tid = w.create_topic('/joint_states', 'sensor_msgs/msg/JointState',
                         offered_qos_profiles=[qos_dict()])
    rng = np.random.default_rng(3)
    data = []
    for i in range(n):
        t = T0 + i * 2_000_000
        tau_ext = 3.0 if i > n // 2 else 0.0
        tau = float(SingleJoint().gravity(0.3)) - tau_ext + 0.01 * rng.standard_normal()
        msg = cdr.encode_joint_state(divmod(t, 10 ** 9), ['joint1'], [0.3], [0.0], [tau])
        w.write(tid, t, msg)
        data.append(msg)
    w.close()
    return data


def test_reprocess_equals_the_core_and_respects_parameters(tmp_path: pathlib.Path,
                                                           capsys: pytest.CaptureFixture
                                                           ) -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from collab_joint_force.conversions import joint_state_arrays, JointMatcher
    from collab_joint_force.core.observer.momentum import MomentumObserver
    from collab_joint_force.schemas import observer as node
    from collab_joint_force.params import defaults
    from rosbags.highlevel import AnyReader
    inputs = _joint_states_bag(tmp_path / 'in')
    assert tool_main(['reprocess', str(tmp_path / 'in'), str(tmp_path / 'out'), '-p',
                      'Ka:=3000.0', '-p', 'Kb:=0.04', '--json']) == 0
    assert '"speed_x_realtime"' in capsys.readouterr().out
    cfg = dict(defaults(node.SCHEMA), Ka=3000.0, Kb=0.04)
    core = MomentumObserver(node.build_model(cfg), node.observer_params(cfg),
                            node.contact_params(cfg))
    matcher = JointMatcher(cfg['joint_names'])
    want = [core.step(*joint_state_arrays(deserialize_message(d, JointState), matcher)).r[0]
            for d in inputs]
    with AnyReader([tmp_path / 'out']) as r:
        est = [r.deserialize(d, c.msgtype) for c, _, d in r.messages()
               if c.topic == '/external_torque']
        contact = [r.deserialize(d, c.msgtype).data for c, _, d in r.messages()
                   if c.topic == '/contact']
        copied = sum(1 for c in r.connections if c.topic == '/joint_states')
    assert [m.effort[0] for m in est] == want
    assert abs(want[-1] - 3.0) < 0.05 and contact[0] is False and contact[-1] is True
    assert copied == 1 and est[0].name == ['joint1']
    assert tool_main(['reprocess', str(tmp_path / 'in'), str(tmp_path / 'bad'), '-p',
                      'Ka:=1e9']) == 2
    assert 'Ka' in capsys.readouterr().err and not (tmp_path / 'bad').exists()
    assert tool_main(['reprocess', str(tmp_path / 'in'), str(tmp_path / 'out')]) == 2
    shutil.rmtree(tmp_path / 'out')
