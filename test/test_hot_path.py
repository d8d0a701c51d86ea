"""The nodes' hot-path conversions give exactly what rclpy's serialization gives."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from collab_joint_force import conversions as cv

FIELDS = ('position', 'velocity', 'effort')


def _msg(rng: np.random.Generator, names: list, counts: tuple, frame: str = '') -> JointState:
    m = JointState()
    m.header.stamp.sec = int(rng.integers(1, 2 ** 31 - 1))
    m.header.stamp.nanosec = int(rng.integers(0, 10 ** 9))
    m.header.frame_id = frame
    m.name = names
    for field, n in zip(FIELDS, counts):
        setattr(m, field, rng.standard_normal(n).tolist())
    return m


def _same(view: object, ref: JointState) -> bool:
    return (view.header.stamp.sec == ref.header.stamp.sec
            and view.header.stamp.nanosec == ref.header.stamp.nanosec
            and view.header.frame_id == ref.header.frame_id
            and list(view.name) == list(ref.name)
            and all(list(getattr(view, f)) == list(getattr(ref, f)) for f in FIELDS))


def test_decoder_layout_cache_matches_rclpy_across_interleaved_layouts() -> None:
    """Layouts of equal size but other lengths or names, interleaved, never take each
    other's cached path (position 2 / velocity 0 and position 0 / velocity 2 are the same
    size)."""
    rng = np.random.default_rng(3)
    cases = [(frame, names, counts) for frame in ('', 'base_link')
             for names in (['joint1'], ['j1', 'jb'], ['ab', 'j1'])
             for counts in itertools.product(range(3), repeat=3)]
    sizes = {}
    for _ in range(3):
        for frame, names, counts in cases:
            ref = _msg(rng, names, counts, frame)
            data = serialize_message(ref)
            sizes.setdefault(len(data), set()).add((frame, tuple(names), counts))
            assert _same(cv.decode_joint_state(data), ref), (frame, names, counts)
    assert any(len(v) > 1 for v in sizes.values()), 'no two layouts of one size were tried'


def test_decoder_after_caching_a_layout_sees_other_names_and_truncation() -> None:
    rng = np.random.default_rng(4)
    ref = _msg(rng, ['joint1'], (1, 1, 1))
    data = serialize_message(ref)
    cv.decode_joint_state(data)
    ref.name = ['joint2']            # same size, other name: not the cached layout
    assert _same(cv.decode_joint_state(serialize_message(ref)), ref)
    with pytest.raises(cv.MessageError):
        cv.decode_joint_state(data[:30])


@pytest.mark.parametrize('names', [['joint1'], ['j1', 'joint_2', 'c']])
@pytest.mark.parametrize('frame', ['', 'base'])
def test_joint_state_encoder_gives_the_message(names: list, frame: str) -> None:
    rng = np.random.default_rng(5)
    for k in range(4):
        for fields in itertools.combinations(FIELDS, k):
            enc = cv.JointStateEncoder(names, fields, frame)
            ref = _msg(rng, names, tuple(len(names) if f in fields else 0 for f in FIELDS),
                       frame)
            data = enc.encode(ref.header.stamp.sec, ref.header.stamp.nanosec,
                              **{f: getattr(ref, f) for f in fields})
            assert deserialize_message(data, JointState) == ref, fields
            assert _same(cv.decode_joint_state(data), ref)


def test_joint_state_encoder_refuses_a_wrong_length() -> None:
    import struct
    with pytest.raises(struct.error):
        cv.JointStateEncoder(['a', 'b'], ('effort',)).encode(1, 2, effort=[1.0])
    with pytest.raises(ValueError, match='unknown'):
        cv.JointStateEncoder(['a'], ('torque',))


@pytest.mark.parametrize('n', [1, 2, 7])
def test_float64_array_encoder_gives_the_message(n: int) -> None:
    enc = cv.Float64ArrayEncoder(n)
    enc.data_offset = 12345
    values = [0.1 * i - 0.3 for i in range(n)]
    ref = Float64MultiArray(data=values)
    ref.layout.data_offset = 12345
    assert deserialize_message(enc.encode(values), Float64MultiArray) == ref
