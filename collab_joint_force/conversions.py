"""Messages <-> numpy, joint-name matching and input checks (no node needed to test them).

Every function here raises :class:`MessageError` with a one-line reason when a message does not
fit; nodes log that reason (rate-limited), count it in diagnostics and drop the message, so a
bad message never reaches an estimate or a command.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

#: Magnitudes beyond these are treated as garbage, not physics (rad, rad/s, Nm).
ABSURD = {'position': 1.0e3, 'velocity': 1.0e4, 'effort': 1.0e5}


class MessageError(ValueError):
    """A message was rejected; ``str(err)`` is the reason."""


def stamp_to_sec(stamp: Any) -> float:
    """builtin_interfaces/Time -> seconds (float)."""
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float, stamp: Any) -> Any:
    """Fill ``stamp`` (builtin_interfaces/Time) from seconds and return it."""
    ns = int(round(t * 1e9))
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)
    return stamp


class JointMatcher:
    """Match the names of incoming JointState messages to a configured joint order.

    The index map is cached against the last name list seen, so the hot path is one list
    comparison when a publisher keeps its order (as every real one does).
    """

    def __init__(self, names: Sequence[str]) -> None:
        if not names:
            raise ValueError('at least one joint name is needed')
        if len(set(names)) != len(names):
            raise ValueError(f'duplicate joint names in {list(names)}')
        self.names = list(names)
        self._last: Optional[list] = None
        self._index: Optional[np.ndarray] = None
        #: True when the last message listed exactly the configured names in order
        self.identity = False

    def index(self, msg_names: Sequence[str]) -> np.ndarray:
        """Indices into the message arrays in configured order; MessageError if they misfit."""
        names = list(msg_names)
        if names == self._last and self._index is not None:
            return self._index
        if len(set(names)) != len(names):
            raise MessageError(f'duplicate joint names {names}')
        where: Dict[str, int] = {n: i for i, n in enumerate(names)}
        missing = [n for n in self.names if n not in where]
        if missing:
            raise MessageError(f'joint names {missing} missing from message names {names}')
        self._index = np.array([where[n] for n in self.names], dtype=np.intp)
        self._last = names
        self.identity = names == self.names
        return self._index


def _field(msg: Any, name: str, n_msg: int, idx: np.ndarray, required: bool) -> np.ndarray:
    values = getattr(msg, name)
    if len(values) == 0 and not required:
        return np.zeros(len(idx))
    if len(values) != n_msg:
        raise MessageError(f'{name} has {len(values)} entries for {n_msg} names')
    arr = np.asarray(values, dtype=float)[idx]
    if not np.all(np.isfinite(arr)):
        raise MessageError(f'non-finite {name} {arr.tolist()}')
    if np.any(np.abs(arr) > ABSURD[name]):
        raise MessageError(f'absurd {name} {arr.tolist()} (limit {ABSURD[name]:g})')
    return arr


#: ABSURD as a column, for checking position / velocity / effort rows at once.
_LIMITS = np.array([[ABSURD['position']], [ABSURD['velocity']], [ABSURD['effort']]])


def joint_state_arrays(msg: Any, matcher: JointMatcher,
                       need: Tuple[str, ...] = ('position', 'velocity', 'effort')
                       ) -> Tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """sensor_msgs/JointState -> (t, q, qd, tau) in configured joint order.

    Fields named in ``need`` must be present with one entry per name; others may be empty
    (then zeros). Non-finite or absurd values, wrong lengths and missing names raise.

    The common case (all three fields complete and sane) takes one array and one comparison
    (NaN compares false, so ``|x| <= limit`` also rejects non-finite values): about 4 us
    instead of 20-40 us field by field; anything else takes the field-by-field path, which
    gives the reason.
    """
    names = msg.name
    idx = matcher.index(names)
    n_msg = len(names)
    stamp = msg.header.stamp
    t = stamp.sec + stamp.nanosec * 1e-9
    if t <= 0.0:
        raise MessageError(f'stamp {t:.9f} s is not set')
    pos, vel, eff = msg.position, msg.velocity, msg.effort
    if len(pos) == n_msg and len(vel) == n_msg and len(eff) == n_msg:
        a = np.array((pos, vel, eff), dtype=float)
        if (np.abs(a) <= _LIMITS).all():
            if not matcher.identity:
                a = a[:, idx]
            return t, a[0], a[1], a[2]
    q = _field(msg, 'position', n_msg, idx, 'position' in need)
    qd = _field(msg, 'velocity', n_msg, idx, 'velocity' in need)
    tau = _field(msg, 'effort', n_msg, idx, 'effort' in need)
    return t, q, qd, tau


def estimate_array(msg: Any, matcher: JointMatcher) -> np.ndarray:
    """An external torque estimate (JointState, ``effort``) -> torques in configured joint
    order, all finite, or MessageError (names missing or duplicated, lengths, non-finite)."""
    names, effort = msg.name, msg.effort
    idx = matcher.index(names)
    if len(effort) != len(names):
        raise MessageError(f'{len(effort)} efforts for {len(names)} names')
    tau = np.array(effort, dtype=float)
    if not matcher.identity:
        tau = tau[idx]
    if not np.isfinite(tau).all():
        raise MessageError(f'non-finite estimate {tau.tolist()}')
    return tau


def expected_array(msg: Any, matcher: JointMatcher) -> np.ndarray:
    """A controller's ``expected_torque`` (JointState, ``effort``) -> torques in configured
    joint order: a joint the message does not name is expected nothing (0), as a controller
    of some of the joints expects nothing of the others (a single-joint law on one joint of an
    arm); MessageError when it names none of them, or as :func:`estimate_array`."""
    try:
        return estimate_array(msg, matcher)    # every joint named: the cached hot path
    except MessageError:
        names = list(msg.name)
        if all(n in names for n in matcher.names):
            raise
    if len(msg.effort) != len(names):
        raise MessageError(f'{len(msg.effort)} efforts for {len(names)} names')
    if len(set(names)) != len(names):
        raise MessageError(f'duplicate joint names {names}')
    where = {n: i for i, n in enumerate(names)}
    if not any(n in where for n in matcher.names):
        raise MessageError(f'none of the joints {matcher.names} in message names {names}')
    e = np.array([msg.effort[where[n]] if n in where else 0.0 for n in matcher.names])
    if not np.isfinite(e).all():
        raise MessageError(f'non-finite expectation {e.tolist()}')
    return e


def float_array(msg: Any, n: int, what: str) -> np.ndarray:
    """std_msgs/Float64MultiArray -> array of length ``n``, all finite, or MessageError."""
    data = msg.data
    if len(data) != n:
        raise MessageError(f'{what} has {len(data)} entries, expected {n}')
    arr = np.array(data, dtype=float)
    if not np.isfinite(arr).all():
        raise MessageError(f'non-finite {what} {arr.tolist()}')
    return arr


def collision_arrays(msg: Any, joints: Sequence[str]) -> Tuple[np.ndarray, np.ndarray]:
    """``(active, residual)`` of ``joints`` from a ``collision`` named vector (JointState:
    ``name`` = ``<joint>/active``, ``<joint>/residual``, ... ; ``position`` the values)."""
    names, values = list(msg.name), list(msg.position)
    if len(names) != len(values):
        raise MessageError(f'{len(names)} names but {len(values)} values')
    table = dict(zip(names, values))
    out = []
    for field in ('active', 'residual'):
        keys = [f'{j}/{field}' for j in joints]
        missing = [k for k in keys if k not in table]
        if missing:
            raise MessageError(f'no {missing[0]}')
        out.append(np.array([table[k] for k in keys], dtype=float))
    if not (np.all(np.isfinite(out[0])) and np.all(np.isfinite(out[1]))):
        raise MessageError('non-finite value')
    return out[0] > 0.5, out[1]


def fill_joint_state(msg: Any, t: float, names: Sequence[str], position: Sequence[float] = (),
                     velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> Any:
    """Fill a sensor_msgs/JointState in place (arrays as plain float lists) and return it."""
    sec_to_stamp(t, msg.header.stamp)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def stamp_key(stamp: Any) -> int:
    """builtin_interfaces/Time (or a decoded :class:`Stamp`) -> integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec
