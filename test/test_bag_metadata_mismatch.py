"""A bag directory whose metadata.yaml disagrees with its .mcap files: the files win.

Bags are written with :class:`BagWriter`, then their metadata.yaml is edited. Reading must
yield exactly what the files hold, each disagreement must be one mismatch naming its field
and file, ``bag info`` prints them, ``bag recover`` rewrites a consistent metadata.yaml, the
player warns once; a listed file that is missing or not MCAP stays a BagError (exit 2). The
real rosbag2 bags of ``../shared/fixtures/rosbag2/`` are consistent and must say so.
"""

from __future__ import annotations

import os
import pathlib
from typing import Callable, List, Tuple

import pytest
import yaml

from conftest import spin_until

from collab_joint_force import cdr
from collab_joint_force.bag.mcap_io import read_summary, scan, ScanResult
from collab_joint_force.bag.metadata import qos_dict
from collab_joint_force.bag.storage import Bag, BagError, BagWriter
from collab_joint_force.replay.tool import main as tool_main

T0 = 1_797_285_062_589_468_135
FIXTURES = ('bag_with_topics_and_service_events', 'cdr_test', 'only_topics', 'talker')
Msg = Tuple[str, int, bytes]


@pytest.fixture
def rosbag2_root(rosbag2: Callable) -> pathlib.Path:
    """../shared/fixtures/rosbag2 with the four rosbag2 bags (conftest's ``rosbag2``: a skip
    naming them without ../shared, a failure when CI is set or ../shared lacks one)."""
    return rosbag2(*FIXTURES)


def _string(text: str) -> bytes:
    raw = text.encode() + b'\x00'
    return b'\x00\x01\x00\x00' + len(raw).to_bytes(4, 'little') + raw


def _bag(uri: pathlib.Path, n: int = 200, **kw: int) -> List[Msg]:
    """/joint_states every 1 ms, /contact every 10th, /unused with no message; closed."""
    w = BagWriter(str(uri), fsync=False, **kw)
    js = w.create_topic('/joint_states', 'sensor_msgs/msg/JointState',
                        offered_qos_profiles=[qos_dict()])
    contact = w.create_topic('/contact', 'std_msgs/msg/Bool', offered_qos_profiles=[qos_dict()])
    w.create_topic('/unused', 'std_msgs/msg/Float64MultiArray')
    msgs: List[Msg] = []
    for i in range(n):
        t = T0 + i * 1_000_000
        data = cdr.encode_joint_state(divmod(t, 10 ** 9), ['joint1'], [0.01 * i], [0.0], [1.0])
        w.write(js, t, data)
        msgs.append(('/joint_states', t, data))
        if i % 10 == 0:
            w.write(contact, t + 1, cdr.encode_bool(i % 20 == 0))
            msgs.append(('/contact', t + 1, cdr.encode_bool(i % 20 == 0)))
    w.close()
    return msgs


def _edit(uri: pathlib.Path, change: Callable[[dict], None]) -> None:
    """Apply ``change`` to the rosbag2_bagfile_information mapping of metadata.yaml."""
    path = uri / 'metadata.yaml'
    doc = yaml.safe_load(path.read_text())
    change(doc['rosbag2_bagfile_information'])
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def _topic(info: dict, name: str) -> dict:
    return next(e for e in info['topics_with_message_count']
                if e['topic_metadata']['name'] == name)


def _in_files(uri: pathlib.Path) -> List[Msg]:
    """Every message of the directory's .mcap files, by a plain scan (not through Bag)."""
    out: List[Msg] = []
    for f in sorted(uri.glob('*.mcap')):
        res = ScanResult()
        out += [(res.channels[m.channel_id].topic, m.log_time, m.data)
                for m in scan(str(f), res)]
    return sorted(out)


def _read(bag: Bag) -> List[Msg]:
    return sorted((m.topic, m.log_time, m.data) for m in bag.messages())


def _fields(bag: Bag) -> List[str]:
    return sorted(m.field for m in bag.mismatches)


# ------------------------------------------------------------------------------ consistent
def test_consistent_bags_report_no_mismatch(tmp_path: pathlib.Path,
                                            capsys: pytest.CaptureFixture) -> None:
    msgs = _bag(tmp_path / 'one')
    split = _bag(tmp_path / 'two', n=3000, max_bagfile_duration=1_000_000_000)
    for name, want in (('one', msgs), ('two', split)):
        bag = Bag(str(tmp_path / name))
        assert bag.mismatches == [], [str(m) for m in bag.mismatches]
        assert bag.metadata == bag.listed_metadata
        assert _read(bag) == sorted(want) == _in_files(tmp_path / name)
        assert tool_main(['info', str(tmp_path / name)]) == 0
        assert 'Warning' not in capsys.readouterr().out
    assert len(Bag(str(tmp_path / 'two')).files) == 3


def test_rosbag2_fixtures_report_no_mismatch(rosbag2_root: pathlib.Path,
                                             capsys: pytest.CaptureFixture) -> None:
    checked = []
    for name in FIXTURES:
        d = rosbag2_root / name
        if not (d / 'metadata.yaml').is_file():
            bare = Bag(str(sorted(d.glob('*.mcap'))[0]))     # only_topics: a single file
            assert bare.mismatches == [] and bare.listed_metadata is None, name
            continue
        bag = Bag(str(d))
        assert bag.mismatches == [], [str(m) for m in bag.mismatches]
        listed = bag.listed_metadata
        assert (bag.metadata.message_count, bag.metadata.starting_time,
                bag.metadata.duration) == (listed.message_count, listed.starting_time,
                                           listed.duration), name
        assert [(t.name, t.type, t.message_count) for t in bag.metadata.topics] == [
            (t.name, t.type, t.message_count) for t in listed.topics], name
        assert len(_read(bag)) == listed.message_count, name
        assert tool_main(['info', str(d)]) == 0
        assert 'Warning' not in capsys.readouterr().out, name
        checked.append(name)
    assert sorted(checked) == ['bag_with_topics_and_service_events', 'cdr_test', 'talker']


# ------------------------------------------------------------------------------ disagreements
def test_wrong_message_counts(tmp_path: pathlib.Path) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d)

    def change(info: dict) -> None:
        _topic(info, '/joint_states')['message_count'] = 1000
        info['message_count'] = 1020
        info['files'][0]['message_count'] = 7
    _edit(d, change)
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs) == _in_files(d)
    assert _fields(bag) == ['files[b_0.mcap].message_count', 'message_count',
                            'topics_with_message_count[/joint_states].message_count']
    by = {m.field: m for m in bag.mismatches}
    topic = by['topics_with_message_count[/joint_states].message_count']
    assert (topic.listed, topic.found, topic.file) == (1000, 200, 'b_0.mcap')
    assert 'says 1000 messages on /joint_states, b_0.mcap has 200' in str(topic)
    assert str(d / 'metadata.yaml') in str(topic)
    assert 'says 1020 messages, b_0.mcap has 220' in str(by['message_count'])
    assert 'says 7 messages, b_0.mcap has 220' in str(by['files[b_0.mcap].message_count'])
    assert bag.topics['/joint_states'].message_count == 200
    assert bag.metadata.message_count == bag.metadata.files[0].message_count == 220
    assert {t.name: t.message_count for t in bag.listed_metadata.topics}['/joint_states'] == 1000


def test_listed_topics_absent_from_the_files(tmp_path: pathlib.Path) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d)

    def change(info: dict) -> None:
        for name, count in (('/ghost', 5), ('/quiet', 0)):
            entry = _topic(info, '/contact')
            info['topics_with_message_count'].append(dict(
                entry, message_count=count,
                topic_metadata=dict(entry['topic_metadata'], name=name,
                                    type='std_msgs/msg/String')))
    _edit(d, change)
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs)
    assert _fields(bag) == ['topics_with_message_count[/ghost]',
                            'topics_with_message_count[/quiet]']
    ghost = next(m for m in bag.mismatches if '/ghost' in m.field)
    assert (ghost.listed, ghost.found) == ('std_msgs/msg/String', None)
    assert 'lists /ghost (std_msgs/msg/String, 5 messages), b_0.mcap has no such topic' in str(
        ghost)
    assert set(bag.topics) == {'/joint_states', '/contact', '/unused'}


def test_file_topic_not_listed_and_other_type(tmp_path: pathlib.Path) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d)

    def change(info: dict) -> None:
        info['topics_with_message_count'].remove(_topic(info, '/contact'))
        _topic(info, '/joint_states')['topic_metadata']['type'] = 'std_msgs/msg/String'
    _edit(d, change)
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs)
    assert _fields(bag) == ['topics_with_message_count[/contact]',
                            'topics_with_message_count[/joint_states].topic_metadata.type']
    by = {m.field: m for m in bag.mismatches}
    unlisted = by['topics_with_message_count[/contact]']
    assert (unlisted.listed, unlisted.found) == (None, 'std_msgs/msg/Bool')
    assert 'does not list /contact, b_0.mcap has it (std_msgs/msg/Bool, 20 messages)' in str(
        unlisted)
    assert 'says /joint_states is std_msgs/msg/String, b_0.mcap has sensor_msgs/msg/' \
        'JointState' in str(by['topics_with_message_count[/joint_states].topic_metadata.type'])
    assert (bag.topics['/contact'].type, bag.topics['/contact'].message_count) == (
        'std_msgs/msg/Bool', 20)
    assert bag.topics['/joint_states'].type == 'sensor_msgs/msg/JointState'
    assert {m.type for m in bag.messages(['/joint_states'])} == {'sensor_msgs/msg/JointState'}


def test_shifted_start_time(tmp_path: pathlib.Path) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d)

    def change(info: dict) -> None:
        info['starting_time']['nanoseconds_since_epoch'] += 1_000_000_000
        info['files'][0]['starting_time']['nanoseconds_since_epoch'] -= 2_500_000_000
    _edit(d, change)
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs)
    assert _fields(bag) == ['files[b_0.mcap].starting_time', 'starting_time']
    by = {m.field: m for m in bag.mismatches}
    assert (by['starting_time'].listed, by['starting_time'].found) == (T0 + 10 ** 9, T0)
    assert f'b_0.mcap starts at {T0} ns (off by 1.000000000 s)' in str(by['starting_time'])
    assert 'off by -2.500000000 s' in str(by['files[b_0.mcap].starting_time'])
    assert bag.metadata.starting_time == bag.metadata.files[0].starting_time == T0
    assert bag.listed_metadata.starting_time == T0 + 10 ** 9


def test_wrong_duration(tmp_path: pathlib.Path) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d)
    real = max(t for _, t, _ in msgs) - T0

    def change(info: dict) -> None:
        info['duration']['nanoseconds'] = 5_000_000_000
        info['files'][0]['duration']['nanoseconds'] = real - 1
    _edit(d, change)
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs)
    assert _fields(bag) == ['duration', 'files[b_0.mcap].duration']
    by = {m.field: m for m in bag.mismatches}
    assert f'says 5.000000000 s, b_0.mcap spans 0.{real:09d} s' in str(by['duration'])
    assert by['files[b_0.mcap].duration'].found == real
    assert bag.metadata.duration == real


def test_split_bag_names_the_file_that_disagrees(tmp_path: pathlib.Path) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d, n=3000, max_bagfile_duration=1_000_000_000)
    before = Bag(str(d)).metadata

    def change(info: dict) -> None:
        info['files'][1]['message_count'] += 3
        _topic(info, '/contact')['message_count'] += 3
    _edit(d, change)
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs) == _in_files(d)
    assert _fields(bag) == ['files[b_1.mcap].message_count',
                            'topics_with_message_count[/contact].message_count']
    by = {m.field: m for m in bag.mismatches}
    n1 = before.files[1].message_count
    assert f'says {n1 + 3} messages, b_1.mcap has {n1}' in str(
        by['files[b_1.mcap].message_count'])
    assert by['topics_with_message_count[/contact].message_count'].file == (
        'b_0.mcap + b_1.mcap + b_2.mcap')
    assert bag.metadata == before


def test_file_without_summary_is_checked_by_a_scan(tmp_path: pathlib.Path) -> None:
    """No summary (cut after DataEnd): counts from a scan; a 0-message topic is no mismatch."""
    d = tmp_path / 'b'
    msgs = _bag(d)
    path = d / 'b_0.mcap'
    raw = path.read_bytes()
    footer = raw[-8 - 29:-8]                        # Footer record, then the closing magic
    assert footer[0] == 0x02
    summary_start = int.from_bytes(footer[9:17], 'little')
    assert raw[summary_start - 13] == 0x0F          # DataEnd (opcode, length 4, crc) before it
    with open(path, 'r+b') as f:
        f.truncate(summary_start)
    assert not read_summary(str(path)).complete
    assert Bag(str(d)).mismatches == []
    _edit(d, lambda info: _topic(info, '/joint_states').update(message_count=198))
    bag = Bag(str(d))
    assert _read(bag) == sorted(msgs)
    assert _fields(bag) == ['topics_with_message_count[/joint_states].message_count']
    assert '/unused' in bag.topics


# ------------------------------------------------------------------------------ hard errors
@pytest.mark.parametrize('content', [b'hello, not a bag', b''], ids=['text', 'empty'])
def test_listed_file_that_is_not_mcap_is_an_error(tmp_path: pathlib.Path, content: bytes,
                                                  capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / 'b'
    _bag(d)
    (d / 'b_0.mcap').write_bytes(content)
    target = str(d / 'b_0.mcap')
    with pytest.raises(BagError, match='not an MCAP') as err:
        Bag(str(d))
    assert target in str(err.value)
    assert tool_main(['info', str(d)]) == 2
    out = capsys.readouterr()
    assert out.out == '' and out.err.count('\n') == 1 and target in out.err, out.err
    assert 'not an MCAP' in out.err


@pytest.mark.parametrize('how', ['deleted', 'extra_entry'])
def test_listed_file_that_is_missing_is_an_error(tmp_path: pathlib.Path, how: str,
                                                 capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / 'b'
    _bag(d)
    if how == 'deleted':
        name = 'b_0.mcap'
        (d / name).unlink()
    else:
        name = 'b_1.mcap'

        def change(info: dict) -> None:
            info['relative_file_paths'].append(name)
            info['files'].append(dict(info['files'][0], path=name))
        _edit(d, change)
    with pytest.raises(BagError, match='listed in .*metadata.yaml but missing') as err:
        Bag(str(d))
    assert str(d / name) in str(err.value)
    assert tool_main(['info', str(d)]) == 2
    out = capsys.readouterr()
    assert out.err.count('\n') == 1 and str(d / name) in out.err and 'missing' in out.err


# ------------------------------------------------------------------------------ bag info, recover
def _mess_up(d: pathlib.Path) -> None:
    def change(info: dict) -> None:
        _topic(info, '/joint_states')['message_count'] = 1000
        info['topics_with_message_count'].remove(_topic(info, '/contact'))
        info['starting_time']['nanoseconds_since_epoch'] += 1_000_000_000
        info['message_count'] = 5
    _edit(d, change)


def test_info_prints_a_line_per_mismatch(tmp_path: pathlib.Path,
                                         capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / 'b'
    _bag(d)
    _mess_up(d)
    bag = Bag(str(d))
    assert len(bag.mismatches) == 4
    assert tool_main(['info', str(d)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ''
    warnings = [line for line in captured.out.splitlines() if line.startswith('Warning:')]
    assert len(warnings) == len(bag.mismatches) + 1
    for m in bag.mismatches:
        assert sum(str(m) in line for line in warnings) == 1, str(m)
    assert f'bag recover {d}' in warnings[-1]
    assert 'Messages:          220' in captured.out          # what the file holds
    assert 'Topic: /contact' in captured.out and 'Count: 200 ' in captured.out


def test_recover_rewrites_a_consistent_metadata_yaml(tmp_path: pathlib.Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    d = tmp_path / 'b'
    msgs = _bag(d)
    _mess_up(d)
    assert Bag(str(d)).mismatches
    assert tool_main(['recover', str(d)]) == 0
    out = capsys.readouterr().out
    assert 'b_0.mcap: complete' in out and 'metadata.yaml: written (220 messages' in out
    assert sorted(os.listdir(d)) == ['b_0.mcap', 'metadata.yaml']       # no .orig
    bag = Bag(str(d))
    assert bag.mismatches == [], [str(m) for m in bag.mismatches]
    assert _read(bag) == sorted(msgs)
    listed = bag.listed_metadata
    assert (listed.message_count, listed.starting_time) == (220, T0)
    assert {t.name: t.message_count for t in listed.topics} == {
        '/joint_states': 200, '/contact': 20, '/unused': 0}


# ------------------------------------------------------------------------------ player
def test_player_warns_once_and_plays_every_message_of_the_file(
        context: object, executor: object, tmp_path: pathlib.Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """metadata.yaml starts 0.3 s late: the player still plays all 50 messages."""
    from rclpy.impl.rcutils_logger import RcutilsLogger
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.player import PlayerNode
    topic = f'/mismatch_{os.getpid()}/chatter'
    d = tmp_path / 'p'
    w = BagWriter(str(d), fsync=False)
    tid = w.create_topic(topic, 'std_msgs/msg/String')
    for i in range(50):
        w.write(tid, 5_000_000_000 + i * 10_000_000, _string(str(i)))
    w.close()

    def change(info: dict) -> None:
        info['starting_time']['nanoseconds_since_epoch'] += 300_000_000
        _topic(info, topic)['message_count'] = 60
    _edit(d, change)
    warned: List[str] = []
    original = RcutilsLogger.warning

    def warning(self: RcutilsLogger, message: str, **kw: object) -> bool:
        if 'metadata.yaml' in str(message):
            warned.append(str(message))
        return original(self, message, **kw)
    monkeypatch.setattr(RcutilsLogger, 'warning', warning)
    player = PlayerNode(context=context, parameter_overrides=[
        Parameter('bag', value=str(d)), Parameter('rate', value=5.0)])
    executor.add_node(player)
    try:
        assert spin_until(executor, lambda: player.done, 10.0) and player.error is None
        assert player.published[topic] == 50
        assert warned == [str(m) for m in player.bag.mismatches] and len(warned) == 2
        assert any('starting_time' in line for line in warned)
    finally:
        executor.remove_node(player)
        player.close()
        player.destroy_node()
