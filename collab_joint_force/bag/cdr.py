"""Exact CDR (XCDR1, little endian) for the few types the offline path reads and writes.

``rclpy.serialization.serialize_message`` returns a buffer longer than the message, with
uninitialised padding at the end (conventions doc pitfall 10), which strict readers (rosbags)
refuse; these encoders produce exactly the bytes a DDS writer puts on the wire (checked against
rosbags' serializer and a raw subscription in the tests). The decoder is a fast path for
``sensor_msgs/msg/JointState`` that yields the same values as ``deserialize_message``.
"""

from __future__ import annotations

import struct
from typing import List, NamedTuple, Sequence, Tuple

import numpy as np

CDR_LE = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')


class Stamp(NamedTuple):
    """builtin_interfaces/Time."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """std_msgs/Header."""

    stamp: Stamp
    frame_id: str


class JointStateView(NamedTuple):
    """The fields of a sensor_msgs/JointState, duck-typed for ``joint_state_arrays``."""

    header: Header
    name: List[str]
    position: List[float]
    velocity: List[float]
    effort: List[float]


def _pad(buf: bytearray, align: int) -> None:
    rem = (len(buf) - 4) % align
    if rem:
        buf += b'\x00' * (align - rem)


def _string(buf: bytearray, text: str) -> None:
    _pad(buf, 4)
    raw = text.encode('utf-8') + b'\x00'
    buf += _U32.pack(len(raw))
    buf += raw


def _doubles(buf: bytearray, values: Sequence[float]) -> None:
    _pad(buf, 4)
    n = len(values)
    buf += _U32.pack(n)
    if n:
        _pad(buf, 8)
        buf += np.asarray(values, dtype='<f8').tobytes()


def encode_joint_state(stamp: Tuple[int, int], names: Sequence[str],
                       position: Sequence[float] = (), velocity: Sequence[float] = (),
                       effort: Sequence[float] = (), frame_id: str = '') -> bytes:
    """sensor_msgs/msg/JointState -> CDR bytes."""
    buf = bytearray(CDR_LE)
    buf += _TIME.pack(int(stamp[0]), int(stamp[1]))
    _string(buf, frame_id)
    _pad(buf, 4)
    buf += _U32.pack(len(names))
    for n in names:
        _string(buf, n)
    for values in (position, velocity, effort):
        _doubles(buf, values)
    return bytes(buf)


def encode_bool(value: bool) -> bytes:
    """std_msgs/msg/Bool -> CDR bytes."""
    return CDR_LE + (b'\x01' if value else b'\x00')


def encode_float64_array(values: Sequence[float]) -> bytes:
    """std_msgs/msg/Float64MultiArray with an empty layout -> CDR bytes."""
    buf = bytearray(CDR_LE)
    buf += _U32.pack(0)          # layout.dim: empty sequence
    buf += _U32.pack(0)          # layout.data_offset
    _doubles(buf, values)
    return bytes(buf)


def _aligned(pos: int, n: int) -> int:
    rem = (pos - 4) % n
    return pos + n - rem if rem else pos


def decode_joint_state(data: bytes) -> JointStateView:
    """CDR bytes of a sensor_msgs/msg/JointState -> its fields; ValueError when malformed.

    Arrays come back as lists of floats, the values ``deserialize_message`` gives.
    """
    if data[:2] != b'\x00\x01':
        raise ValueError('not little-endian CDR')
    unpack = struct.unpack_from
    try:
        sec, nanosec, n = unpack('<iII', data, 4)
        pos = 16 + n
        frame_id = data[16:pos - 1].decode('utf-8')
        pos = _aligned(pos, 4)
        (count,) = unpack('<I', data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos = _aligned(pos, 4)
            (n,) = unpack('<I', data, pos)
            names.append(data[pos + 4:pos + 3 + n].decode('utf-8'))
            pos += 4 + n
        arrays = []
        for _ in range(3):
            pos = _aligned(pos, 4)
            (n,) = unpack('<I', data, pos)
            pos += 4
            if n:
                pos = _aligned(pos, 8)
                arrays.append(list(unpack(f'<{n}d', data, pos)))
                pos += 8 * n
            else:
                arrays.append([])
        if pos > len(data):
            raise ValueError('truncated')
    except (struct.error, UnicodeDecodeError) as exc:
        raise ValueError(f'malformed JointState CDR: {exc}') from None
    return JointStateView(Header(Stamp(sec, nanosec), frame_id), names, arrays[0], arrays[1],
                          arrays[2])
