"""The hot-path shortcuts give what the slow paths give: CDR decoding, joint_state_arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from collab_joint_force.conversions import JointMatcher, MessageError, _field, joint_state_arrays
from collab_joint_force.cdr import decode_joint_state


def _js(names, pos=(), vel=(), eff=(), sec=12, nsec=345, frame=''):
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.header.frame_id = frame
    m.name = list(names)
    m.position, m.velocity, m.effort = list(pos), list(vel), list(eff)
    return m


@pytest.mark.parametrize('msg', [
    _js(['joint1'], [0.1], [0.2], [0.3]),
    _js(['a', 'bb', 'ccc', 'dddd', 'é', 'f', 'g'], range(7), [], [math.nan] * 7, frame='base'),
    _js([], frame='x'),
    _js(['j1', 'j2'], [1e300, -0.0], [math.inf, 2.0], [], sec=-3, nsec=999999999),
])
def test_decode_matches_rclpy(msg):
    raw = serialize_message(msg)
    ours, theirs = decode_joint_state(raw), deserialize_message(raw, JointState)
    assert (ours.header.stamp.sec, ours.header.stamp.nanosec) == \
        (theirs.header.stamp.sec, theirs.header.stamp.nanosec)
    assert ours.header.frame_id == theirs.header.frame_id
    assert list(ours.name) == list(theirs.name)
    for f in ('position', 'velocity', 'effort'):
        np.testing.assert_array_equal(np.asarray(getattr(ours, f)),
                                      np.asarray(getattr(theirs, f)))


def test_decode_rejects_truncated_data():
    raw = serialize_message(_js(['joint1'], [0.1], [0.2], [0.3]))
    with pytest.raises(MessageError):
        decode_joint_state(raw[:30])


def _slow(msg, matcher, need=('position', 'velocity', 'effort')):
    idx = matcher.index(msg.name)
    n = len(msg.name)
    return tuple(_field(msg, f, n, idx, f in need) for f in ('position', 'velocity', 'effort'))


@pytest.mark.parametrize('names,pos,vel,eff', [
    (['j1', 'j2'], [0.1, 0.2], [0.3, 0.4], [0.5, 0.6]),
    (['j2', 'j1'], [0.1, 0.2], [0.3, 0.4], [0.5, 0.6]),            # reordered
    (['x', 'j1', 'j2'], [9.0, 0.1, 0.2], [9.0, 0.3, 0.4], [9.0, 0.5, 0.6]),   # a superset
    (['j1', 'j2'], [0.1, 0.2], [], [0.5, 0.6]),                    # no velocity
    (['j1', 'j2'], [0.1, math.nan], [0.3, 0.4], [0.5, 0.6]),       # non-finite
    (['j1', 'j2'], [0.1, 0.2], [0.3, 2e4], [0.5, 0.6]),            # absurd
    (['j1', 'j2'], [0.1, 0.2], [0.3], [0.5, 0.6]),                 # wrong length
])
def test_joint_state_arrays_fast_path_is_the_slow_path(names, pos, vel, eff):
    for msg in (_js(names, pos, vel, eff),
                decode_joint_state(serialize_message(_js(names, pos, vel, eff)))):
        for need in (('position', 'velocity', 'effort'), ('position',)):
            m1, m2 = JointMatcher(['j1', 'j2']), JointMatcher(['j1', 'j2'])
            try:
                want = _slow(msg, m2, need)
            except MessageError as exc:
                with pytest.raises(MessageError, match=str(exc).split(' ')[0]):
                    joint_state_arrays(msg, m1, need)
                continue
            t, q, qd, tau = joint_state_arrays(msg, m1, need)
            assert t == pytest.approx(12.000000345)
            for a, b in zip((q, qd, tau), want):
                np.testing.assert_array_equal(a, b)
