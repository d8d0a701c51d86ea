"""Exact CDR (XCDR1, little endian) of the few types the package reads and writes raw.

``rclpy.serialization.serialize_message`` returns a buffer longer than the message, with
uninitialised padding at the end (``docs/bags.md``, "Serialized bytes"), which strict readers
(rosbags) refuse; these encoders produce exactly the bytes a DDS writer puts on the wire
(checked against rosbags' serializer and a raw subscription in the tests). One JointState is
decoded by :func:`decode_joint_state`, the package's one decoder (the nodes' raw
subscriptions and the offline replay); here too are the batch decoder of a run of
equal-layout JointStates (:func:`decode_joint_states`, the same values) and the decoders of
the std_msgs types.
"""

from __future__ import annotations

import struct
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.conversions import MessageError

#: How the nodes turn a received JointState into Python: ``cdr`` = a raw subscription decoded by
#: :func:`decode_joint_state` (3 us), ``rclpy`` = rclpy's message object (15-25 us: it runs the
#: generated Python constructors and setters of JointState, Header and Time).
DECODERS = ('cdr', 'rclpy')

_HEAD = struct.Struct('<iII')        # stamp.sec, stamp.nanosec, frame_id length
_U32 = struct.Struct('<I')


class Stamp:
    """builtin_interfaces/Time as decoded: ``sec``, ``nanosec``."""

    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class Header:
    """std_msgs/Header as decoded: ``stamp``, ``frame_id``."""

    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp: Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class JointStateView:
    """A decoded sensor_msgs/JointState: the attributes the nodes read (arrays as tuples).

    What :func:`decode_joint_state` returns, whatever the encapsulation.
    """

    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')

    def __init__(self, header: Header, name: List[str], position: Sequence[float],
                 velocity: Sequence[float], effort: Sequence[float]) -> None:
        self.header, self.name = header, name
        self.position, self.velocity, self.effort = position, velocity, effort


def cdr_align(pos: int, n: int) -> int:
    """``pos`` rounded up to a multiple of ``n`` counted from the end of the 4-byte CDR
    encapsulation header (where XCDR1 alignment starts)."""
    return pos + (-(pos - 4) % n)


Floats = Tuple[float, ...]


def parse_joint_state_cdr(data: bytes) -> Tuple[int, int, str, List[str], Floats, Floats,
                                                Floats]:
    """Little-endian plain CDR of a sensor_msgs/JointState -> ``(sec, nanosec, frame_id,
    names, position, velocity, effort)``, the values rclpy's ``deserialize_message`` gives
    (arrays as tuples): the parsing step of :func:`decode_joint_state`, which everything
    else calls. Malformed or truncated data raises :class:`MessageError` (a ``ValueError``).
    """
    unpack = _U32.unpack_from
    try:
        sec, nanosec, n = _HEAD.unpack_from(data, 4)
        frame_id = data[16:15 + n].decode('utf-8') if n else ''
        pos = cdr_align(16 + n, 4)
        (count,) = unpack(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos = cdr_align(pos, 4)
            (n,) = unpack(data, pos)
            names.append(data[pos + 4:pos + 3 + n].decode('utf-8'))
            pos += 4 + n
        arrays: List[Floats] = []
        for _ in range(3):
            pos = cdr_align(pos, 4)
            (n,) = unpack(data, pos)
            pos += 4
            if n:
                pos = cdr_align(pos, 8)
                arrays.append(struct.unpack_from(f'<{n}d', data, pos))
                pos += 8 * n
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError) as exc:
        raise MessageError(f'malformed JointState ({len(data)} bytes): {exc}') from None
    if pos > len(data):
        raise MessageError(f'truncated JointState ({len(data)} bytes)')
    return sec, nanosec, frame_id, names, arrays[0], arrays[1], arrays[2]


class _Layout:
    """Where everything lies in one JointState layout (frame id, names, array lengths): a
    message of that layout is then one ``unpack_from`` (stamp, lengths and values, the
    names and frame id skipped as pad bytes) and one comparison of the skipped bytes."""

    __slots__ = ('size', 'region', 'struct', 'count_at', 'counts', 'frame_id', 'names')

    def __init__(self, data: bytes, frame_id: str, names: List[str],
                 counts: Tuple[int, int, int]) -> None:
        pos = 16 + _U32.unpack_from(data, 12)[0]       # end of the frame id (with its NUL)
        pos = cdr_align(pos, 4) + 4                        # the names' count
        for _ in names:
            pos = cdr_align(pos, 4)
            pos += 4 + _U32.unpack_from(data, pos)[0]
        self.size, self.region = len(data), bytes(data[12:pos])
        fmt, at, self.count_at = ['<iI', f'{pos - 12}x'], pos, []
        index = 2
        for n in counts:
            start = cdr_align(at, 4)
            fmt.append(f'{start - at}xI')
            self.count_at.append(index)
            at, index = start + 4, index + 1
            if n:
                start = cdr_align(at, 8)
                fmt.append(f'{start - at}x{n}d')
                at, index = start + 8 * n, index + n
        self.struct = struct.Struct(''.join(fmt))
        self.counts, self.frame_id, self.names = counts, frame_id, names

    def decode(self, data: bytes) -> Optional[JointStateView]:
        """``data`` decoded if it has this layout, else None."""
        if data[12:12 + len(self.region)] != self.region:
            return None
        v = self.struct.unpack_from(data, 4)
        c0, c1, c2 = self.count_at
        if (v[c0], v[c1], v[c2]) != self.counts:
            return None
        return JointStateView(Header(Stamp(v[0], v[1]), self.frame_id), list(self.names),
                              v[c0 + 1:c1], v[c1 + 1:c2], v[c2 + 1:])


_LAYOUTS: Dict[int, _Layout] = {}     # by message size: one publisher's samples share one


def decode_joint_state(data: bytes) -> JointStateView:
    """Serialized sensor_msgs/JointState -> a :class:`JointStateView` (arrays as tuples).

    The package's one JointState decoder: the nodes' raw subscriptions and the offline path
    (``bag``) both call it, so a message reads the same live and in a replay. Little-endian
    plain CDR (what Fast DDS and Cyclone DDS send and bags hold) is decoded here
    (:func:`parse_joint_state_cdr`), the same values as rclpy's ``deserialize_message``; any
    other encapsulation (big endian) goes to rclpy, and its message is returned as a view
    too. Data that cannot be read raises :class:`MessageError` (a ``ValueError``).
    A message of the same layout as an earlier one of its size (the same frame id, names and
    array lengths: every sample of a publisher) takes :class:`_Layout`'s one-unpack path,
    1.5 us instead of 4.5.
    """
    if data[:2] != b'\x00\x01':
        return _decode_by_rclpy(data)
    layout = _LAYOUTS.get(len(data))
    if layout is not None:
        view = layout.decode(data)
        if view is not None:
            return view
    sec, nanosec, frame_id, names, position, velocity, effort = parse_joint_state_cdr(data)
    counts = (len(position), len(velocity), len(effort))
    if len(_LAYOUTS) > 32:
        _LAYOUTS.clear()
    _LAYOUTS[len(data)] = _Layout(data, frame_id, names, counts)
    return JointStateView(Header(Stamp(sec, nanosec), frame_id), names, position, velocity,
                          effort)


def _decode_by_rclpy(data: bytes) -> JointStateView:
    """Any JointState encapsulation through rclpy (imported only then)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    try:
        m = deserialize_message(data, JointState)
    except Exception as exc:  # noqa: BLE001 - rclpy raises several kinds on garbage
        raise MessageError(f'undecodable JointState ({len(data)} bytes): {exc}') from None
    stamp = m.header.stamp
    return JointStateView(Header(Stamp(stamp.sec, stamp.nanosec), m.header.frame_id),
                          list(m.name), tuple(m.position), tuple(m.velocity),
                          tuple(m.effort))


CDR_LE = b'\x00\x01\x00\x00'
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
    :func:`collab_joint_force.cdr.decode_joint_state` gives.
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
