"""rosbag2's MCAP storage presets (none, fastwrite, zstd_fast, zstd_small) written and read back
by this package, mcap's own reader and rosbags; every MCAP chunk compression read."""

from __future__ import annotations

import pathlib
from typing import List, Tuple

import pytest

from collab_joint_force import cdr
from collab_joint_force.bag.mcap_io import PRESETS, read_summary, scan, ScanResult
from collab_joint_force.bag.storage import Bag, BagWriter
from collab_joint_force.replay.tool import info_text

T0 = 1_700_000_000_000_000_000


def _messages(n: int) -> List[Tuple[int, bytes]]:
    return [(T0 + i * 1_000_000, cdr.encode_joint_state(
        divmod(T0 + i * 1_000_000, 10 ** 9), ['joint1'], [0.001 * i], [0.1], [2.0 + i]))
        for i in range(n)]


def _write(uri: pathlib.Path, msgs: List[Tuple[int, bytes]], **kw: object) -> pathlib.Path:
    w = BagWriter(str(uri), **kw)
    tid = w.create_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for t, data in msgs:
        w.write(tid, t, data)
    w.close()
    return uri / f'{uri.name}_0.mcap'


def _layout(path: pathlib.Path) -> tuple:
    """(chunk compressions, footer summary CRC, message indexes present) as mcap reads them."""
    from mcap.records import Chunk, Footer, MessageIndex
    from mcap.stream_reader import StreamReader
    with open(path, 'rb') as f:
        records = list(StreamReader(f, emit_chunks=True).records)
    chunks = [r.compression for r in records if isinstance(r, Chunk)]
    footer = next(r for r in records if isinstance(r, Footer))
    return chunks, footer.summary_crc, any(isinstance(r, MessageIndex) for r in records)


@pytest.mark.parametrize('preset', list(PRESETS))
def test_presets_write_what_rosbag2_writes_and_every_reader_agrees(
        tmp_path: pathlib.Path, preset: str) -> None:
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    msgs = _messages(3000)
    path = _write(tmp_path / 'b', msgs, preset=preset)
    chunks, summary_crc, indexed = _layout(path)
    if preset == 'fastwrite':
        assert chunks == [] and summary_crc == 0 and not indexed
        assert 'no message index (file order)' in info_text(str(tmp_path / 'b'))
    else:
        want = '' if preset == 'none' else 'zstd'
        assert chunks and set(chunks) == {want} and summary_crc != 0 and indexed
        assert 'complete, indexed' in info_text(str(tmp_path / 'b'))
    ours = [(m.log_time, m.data) for m in Bag(str(tmp_path / 'b')).messages()]
    with open(path, 'rb') as f:
        theirs = [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages()]
    with AnyReader([tmp_path / 'b']) as r:
        third = [(t, bytes(raw)) for _, t, raw in r.messages()]
    assert ours == theirs == third == msgs


def test_zstd_presets_shrink_the_bag(tmp_path: pathlib.Path) -> None:
    msgs = _messages(5000)
    size = {p: _write(tmp_path / p, msgs, preset=p).stat().st_size for p in PRESETS}
    assert size['zstd_small'] < size['zstd_fast'] < 0.5 * size['none'], size


def test_every_mcap_compression_is_read(tmp_path: pathlib.Path) -> None:
    """Files from mcap's own Python writer: zstd, lz4 and none, read in full."""
    from mcap.writer import CompressionType, Writer
    msgs = _messages(2000)
    for comp in (CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE):
        path = tmp_path / f'{comp.name.lower()}.mcap'
        with open(path, 'wb') as f:
            w = Writer(f, compression=comp, chunk_size=16384)
            w.start(profile='ros2', library='test')
            sid = w.register_schema('sensor_msgs/msg/JointState', 'ros2msg', b'')
            cid = w.register_channel('/joint_states', 'cdr', sid)
            for t, data in msgs:
                w.add_message(cid, t, data, t)
            w.finish()
        assert [(m.log_time, m.data) for m in Bag(str(path)).messages()] == msgs, comp


def test_a_truncated_zstd_chunk_salvages_its_whole_blocks(tmp_path: pathlib.Path) -> None:
    msgs = _messages(20000)
    path = _write(tmp_path / 'z', msgs, preset='zstd_small')
    whole = len(list(scan(str(path))))
    assert whole == len(msgs)
    (ci,) = read_summary(str(path)).chunk_indexes     # one chunk: cut it in its middle
    with open(path, 'r+b') as f:
        f.truncate(ci.chunk_start_offset + ci.chunk_length // 2)
    res = ScanResult()
    got = [(m.log_time, m.data) for m in scan(str(path), res)]
    assert res.truncated and res.salvaged_partial_chunk
    assert 0 < len(got) < len(msgs) and got == msgs[:len(got)]
    assert not read_summary(str(path)).complete


def test_a_damaged_zstd_chunk_is_an_error_naming_the_file(tmp_path: pathlib.Path) -> None:
    from collab_joint_force.bag.mcap_io import iter_messages, McapError
    path = _write(tmp_path / 'z', _messages(3000), preset='zstd_fast')
    s = read_summary(str(path))
    ci = s.chunk_indexes[0]
    raw = bytearray(path.read_bytes())
    payload = ci.chunk_start_offset + 53           # record head, times, sizes, 'zstd'
    assert raw[payload:payload + 4] == b'\x28\xb5\x2f\xfd'      # the zstd frame magic
    raw[payload:payload + 4] = bytes(4)
    path.write_bytes(bytes(raw))
    with pytest.raises(McapError, match=f'{path}: chunk at offset'):
        list(iter_messages(str(path), summary=s))


def test_unknown_preset_is_refused(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ValueError, match='unknown storage preset'):
        BagWriter(str(tmp_path / 'x'), preset='zstd_tiny')
    assert not (tmp_path / 'x').exists()


def test_recorder_writes_its_preset(context: object, executor: object,
                                    tmp_path: pathlib.Path) -> None:
    import os
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from conftest import spin_until
    from collab_joint_force.nodes.recorder import RecorderNode
    topic = f'/bag_compression_{os.getpid()}/chatter'
    node = Node('bag_compression_pub', context=context)
    pub = node.create_publisher(String, topic, 1000)
    rec = RecorderNode(context=context, parameter_overrides=[
        Parameter('uri', value=str(tmp_path / 'rec')), Parameter('topics', value=[topic]),
        Parameter('storage_preset_profile', value='zstd_fast')])
    for n in (node, rec):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: topic in rec.subscriptions_by_topic
                          and pub.get_subscription_count() > 0, 10.0)
        for i in range(500):
            pub.publish(String(data=f'message {i} ' * 4))
        assert spin_until(executor, lambda: rec.counts[topic] == 500, 10.0), rec.counts
    finally:
        rec.close()
        for n in (node, rec):
            executor.remove_node(n)
            n.destroy_node()
    chunks, _, indexed = _layout(tmp_path / 'rec' / 'rec_0.mcap')
    assert chunks == ['zstd'] and indexed
    assert len(list(Bag(str(tmp_path / 'rec')).messages())) == 500


def test_compressed_chunks_are_written_off_the_caller_in_order(tmp_path: pathlib.Path) -> None:
    """Many small zstd chunks, each compressed in the writer's thread while the next fills:
    every reader gets every message in order, the chunk index matches the file."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    msgs = _messages(3000)
    w = BagWriter(str(tmp_path / 'm'), preset='zstd_small', chunk_size=4096)
    tid = w.create_topic('/joint_states', 'sensor_msgs/msg/JointState')
    in_flight = 0
    for t, data in msgs:
        w.write(tid, t, data)
        in_flight += w.writer._inflight is not None
    w.close()
    assert in_flight > 0                       # chunks were handed to the writer's thread
    path = tmp_path / 'm' / 'm_0.mcap'
    chunks, _, indexed = _layout(path)
    assert len(chunks) > 20 and set(chunks) == {'zstd'} and indexed
    with open(path, 'rb') as f:
        theirs = [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(
            log_time_order=False)]
    with AnyReader([tmp_path / 'm']) as r:
        third = [(t, bytes(raw)) for _, t, raw in r.messages()]
    ours = [(m.log_time, m.data) for m in Bag(str(tmp_path / 'm')).messages()]
    assert ours == theirs == third == msgs
