"""Exact CDR (XCDR1, little endian) for the few types the offline path reads and writes.

``rclpy.serialization.serialize_message`` returns a buffer longer than the message, with
uninitialised padding at the end (``docs/bags.md``, "Serialized bytes"), which strict readers
(rosbags) refuse; these encoders produce exactly the bytes a DDS writer puts on the wire
(checked against rosbags' serializer and a raw subscription in the tests). One JointState is
decoded by :func:`collab_joint_force.conversions.decode_joint_state`, the package's one
decoder (the nodes' too); here are the batch decoder of a run of equal-layout JointStates
(:func:`decode_joint_states`, the same values) and the decoders of the std_msgs types.
"""

from __future__ import annotations

import struct
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.conversions import cdr_align

CDR_LE = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')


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


# ------------------------------------------------------------------------------- batches
class JointStateLayout(NamedTuple):
    """Where the fields of a JointState sit when names, frame_id and array sizes are fixed.

    ``width`` bytes; ``fields``: (offset, count) of position, velocity, effort; ``fixed``:
    indices of the bytes every message of the layout shares (encapsulation, frame_id, names,
    sequence lengths; not the stamp, the doubles or the padding); ``template``: the bytes of
    the message the layout was read from.
    """

    width: int
    names: List[str]
    frame_id: str
    fields: Tuple[Tuple[int, int], ...]
    fixed: np.ndarray
    template: np.ndarray


def joint_state_layout(data: bytes) -> Optional['JointStateLayout']:
    """The layout of one little-endian CDR JointState, or None when it cannot be read."""
    if data[:2] != b'\x00\x01':
        return None
    unpack = struct.unpack_from
    fixed = list(range(4)) + list(range(12, 16))
    try:
        (n,) = unpack('<I', data, 12)
        pos = 16 + n
        fixed += range(16, pos)
        frame_id = data[16:pos - 1].decode('utf-8')
        pos = cdr_align(pos, 4)
        (count,) = unpack('<I', data, pos)
        fixed += range(pos, pos + 4)
        pos += 4
        names = []
        for _ in range(count):
            pos = cdr_align(pos, 4)
            (n,) = unpack('<I', data, pos)
            names.append(data[pos + 4:pos + 3 + n].decode('utf-8'))
            fixed += range(pos, pos + 4 + n)
            pos += 4 + n
        fields = []
        for _ in range(3):
            pos = cdr_align(pos, 4)
            (n,) = unpack('<I', data, pos)
            fixed += range(pos, pos + 4)
            pos += 4
            if n:
                pos = cdr_align(pos, 8)
            fields.append((pos, n))
            pos += 8 * n
    except (struct.error, UnicodeDecodeError):
        return None
    if pos > len(data):
        return None
    return JointStateLayout(len(data), names, frame_id, tuple(fields),
                            np.array(fixed, dtype=np.int64),
                            np.frombuffer(data, dtype=np.uint8))


def decode_joint_states(rows: np.ndarray, layout: JointStateLayout
                        ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, List[np.ndarray]]:
    """(k, width) uint8 payloads -> ``(match, sec, nanosec, [position, velocity, effort])``.

    ``match`` (k,) bool: the row has ``layout`` (same names, frame_id and sizes); the other
    columns are meaningful only there. Arrays are (k, count) float64, the values
    :func:`collab_joint_force.conversions.decode_joint_state` gives.
    """
    k = rows.shape[0]
    fixed = layout.fixed
    match = (rows[:, fixed] == layout.template[fixed]).all(axis=1)
    sec = np.ascontiguousarray(rows[:, 4:8]).view('<i4').reshape(k)
    nanosec = np.ascontiguousarray(rows[:, 8:12]).view('<u4').reshape(k)
    arrays = [np.ascontiguousarray(rows[:, off:off + 8 * n]).view('<f8').reshape(k, n)
              .astype(float) for off, n in layout.fields]
    return match, sec, nanosec, arrays


def encode_joint_states(sec: np.ndarray, nanosec: np.ndarray, names: Sequence[str],
                        position: Optional[np.ndarray] = None,
                        velocity: Optional[np.ndarray] = None,
                        effort: Optional[np.ndarray] = None, frame_id: str = '') -> List[bytes]:
    """k JointStates at once (arrays (k, count) or None = empty): what k calls of
    :func:`encode_joint_state` give, byte for byte."""
    k = len(sec)
    if k == 0:
        return []
    cols = [None if a is None else np.asarray(a, dtype='<f8').reshape(k, -1)
            for a in (position, velocity, effort)]
    template = encode_joint_state((0, 0), names, *[() if a is None else [0.0] * a.shape[1]
                                                   for a in cols], frame_id=frame_id)
    layout = joint_state_layout(template)
    w = layout.width
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (k, 1))
    rows[:, 4:8] = np.asarray(sec, dtype='<i4').reshape(k, 1).view(np.uint8)
    rows[:, 8:12] = np.asarray(nanosec, dtype='<u4').reshape(k, 1).view(np.uint8)
    for (off, n), a in zip(layout.fields, cols):
        if a is not None and n:
            rows[:, off:off + 8 * n] = np.ascontiguousarray(a).view(np.uint8)
    blob = rows.tobytes()
    return [blob[i:i + w] for i in range(0, k * w, w)]


# ------------------------------------------------------------------------------- std_msgs
class Float64ArrayView(NamedTuple):
    """A decoded std_msgs/msg/Float64MultiArray (``data`` only; the layout is skipped)."""

    data: List[float]


def decode_float64_array(data: bytes) -> Float64ArrayView:
    """CDR bytes of a std_msgs/msg/Float64MultiArray -> its data; ValueError when malformed."""
    if data[:2] != b'\x00\x01':
        raise ValueError('not little-endian CDR')
    unpack = struct.unpack_from
    try:
        (dims,) = unpack('<I', data, 4)
        pos = 8
        for _ in range(dims):
            pos = cdr_align(pos, 4)
            (n,) = unpack('<I', data, pos)
            pos = cdr_align(pos + 4 + n, 4) + 8            # label, size, stride
        pos = cdr_align(pos, 4) + 4                        # data_offset
        (n,) = unpack('<I', data, pos)
        pos += 4
        values: List[float] = []
        if n:
            pos = cdr_align(pos, 8)
            values = list(unpack(f'<{n}d', data, pos))
            pos += 8 * n
    except struct.error as exc:
        raise ValueError(f'malformed Float64MultiArray CDR: {exc}') from None
    if pos > len(data):
        raise ValueError('truncated')
    return Float64ArrayView(values)


def decode_bool(data: bytes) -> bool:
    """CDR bytes of a std_msgs/msg/Bool -> its value; ValueError when malformed."""
    if data[:2] != b'\x00\x01' or len(data) < 5:
        raise ValueError('not a little-endian CDR Bool')
    return data[4] != 0
