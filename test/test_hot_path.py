"""The nodes' hot-path decoder gives exactly what rclpy's deserialization gives."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from collab_joint_force import cdr, conversions as cv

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
            assert _same(cdr.decode_joint_state(data), ref), (frame, names, counts)
    assert any(len(v) > 1 for v in sizes.values()), 'no two layouts of one size were tried'


def test_decoder_after_caching_a_layout_sees_other_names_and_truncation() -> None:
    rng = np.random.default_rng(4)
    ref = _msg(rng, ['joint1'], (1, 1, 1))
    data = serialize_message(ref)
    cdr.decode_joint_state(data)
    ref.name = ['joint2']            # same size, other name: not the cached layout
    assert _same(cdr.decode_joint_state(serialize_message(ref)), ref)
    with pytest.raises(cv.MessageError):
        cdr.decode_joint_state(data[:30])
