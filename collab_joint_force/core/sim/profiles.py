"""Declarative scalar time functions f(t), built from plain dicts (scenario YAML, ROS parameters).

A spec is a dict with a ``type`` key; times are in seconds, values in whatever unit the consumer
expects (Nm for torques and desired forces, N/m for stiffness, rad for positions):

* ``{'type': 'constant', 'value': v}``; a bare number is accepted as a constant too.
* ``{'type': 'steps', 'times': [t0, ...], 'values': [v0, ...], 'initial': 0.0}``: piecewise
  constant, ``v_i`` on ``[t_i, t_{i+1})``, the last value held after the last time, ``initial``
  before ``t0``. Times strictly increasing, same length as values.
* ``{'type': 'piecewise_linear', 'times': [...], 'values': [...]}``: linear interpolation
  through the points, the end values held outside ``[t0, t_last]``.
* ``{'type': 'sine', 'offset': 0, 'amplitude': 1, 'freq_hz': 1, 'phase': 0, 'start': 0,
  'end': inf}``: ``offset + amplitude sin(2 pi freq_hz (t - start) + phase)`` on
  ``[start, end]``, ``offset`` outside (phase in rad, measured from ``start``).
* ``{'type': 'ramp', 'start': 0, 'initial': 0, 'end': t1, 'final': v1}`` (straight line from
  ``(start, initial)`` to ``(end, final)``, held outside) or ``{'type': 'ramp', 'start': 0,
  'initial': 0, 'slope': s, 'end': inf}`` (``initial + s (t - start)`` from ``start``, held
  after ``end``).
* ``{'type': 'sum', 'terms': [spec, ...]}``: sum of the terms.
* ``{'type': 'paper_eq15'}``: the paper's disturbance (eq. 15) [Nm]: 3 for t in [1, 2],
  5 t - 15 for t in [3, 4], 0 elsewhere.
* ``{'type': 'paper_eq16'}``: the paper's stiffness schedule (eq. 16) [N/m]: 10000 on [1, 2),
  8000 on [2, 3), 2000 on [3, 4]. Outside [1, 4] the boundary values are *held* (10000 before
  1 s, 2000 after 4 s): a surface that exists has a stiffness, and a zero stiffness would silently
  remove the environment. Build a ``steps`` spec for any other choice.

Every profile has ``__call__(t)``, ``derivative(t)`` (right derivative, 0 at jumps) and
``max_abs()`` (an upper bound of ``|f|`` over all t, used for the plant's stiffness check) and
``min_bound()`` (a lower bound of ``f``: a stiffness schedule must not go below 0).
Bad specs raise ``ValueError`` with a message naming the offending key.
"""

from __future__ import annotations

import bisect
import math
import numbers
from typing import Any, Mapping, Sequence, Union

SpecLike = Union['Profile', Mapping[str, Any], float, int]

PAPER_EQ16_SPEC: dict = {
    'type': 'steps', 'times': [2.0, 3.0], 'values': [8000.0, 2000.0], 'initial': 10000.0}


def _num(spec: Mapping[str, Any], key: str, default: Any = None, where: str = '') -> float:
    """Read ``spec[key]`` as a finite float (``end`` may be +inf); ``default`` None = required."""
    if key not in spec:
        if default is None:
            raise ValueError(f'profile {where}: missing required key {key!r}')
        return float(default)
    val = spec[key]
    if isinstance(val, bool) or not isinstance(val, numbers.Real):
        raise ValueError(f'profile {where}: {key!r} must be a number, got {val!r}')
    val = float(val)
    if math.isnan(val) or (math.isinf(val) and not (key == 'end' and val > 0.0)):
        raise ValueError(f'profile {where}: {key!r} must be finite, got {val!r}')
    return val


def _nums(spec: Mapping[str, Any], key: str, where: str) -> list[float]:
    if key not in spec:
        raise ValueError(f'profile {where}: missing required key {key!r}')
    seq = spec[key]
    if hasattr(seq, 'tolist'):  # numpy arrays from parameter conversions
        seq = seq.tolist()
    if not isinstance(seq, (list, tuple)):
        raise ValueError(f'profile {where}: {key!r} must be a list of numbers, got {seq!r}')
    if len(seq) == 0:
        raise ValueError(f'profile {where}: {key!r} must not be empty')
    return [_num({key: v}, key, where=where) for v in seq]


def _check_keys(spec: Mapping[str, Any], allowed: set, where: str) -> None:
    extra = set(spec) - allowed - {'type'}
    if extra:
        raise ValueError(f'profile {where}: unknown key(s) {sorted(extra)}; '
                         f'allowed: {sorted(allowed)}')


def _times_values(spec: Mapping[str, Any], where: str) -> tuple[list[float], list[float]]:
    times = _nums(spec, 'times', where)
    values = _nums(spec, 'values', where)
    if len(times) != len(values):
        raise ValueError(f'profile {where}: times and values have different lengths '
                         f'({len(times)} != {len(values)})')
    for a, b in zip(times, times[1:]):
        if not b > a:
            raise ValueError(f'profile {where}: times must be strictly increasing '
                             f'({a} then {b})')
    return times, values


class Profile:
    """A scalar function of time. Build with :meth:`from_spec`; ``spec`` keeps the dict."""

    spec: dict

    def __call__(self, t: float) -> float:
        raise NotImplementedError

    def derivative(self, t: float) -> float:
        """Right derivative df/dt at t [unit/s]; 0 at and between jumps."""
        raise NotImplementedError

    def max_abs(self) -> float:
        """Upper bound of |f(t)| over all t (may be inf for an unbounded ramp)."""
        raise NotImplementedError

    def min_bound(self) -> float:
        """Lower bound of f(t) over all t: the minimum of a constant, steps, piecewise-linear
        or ramp (-inf for one falling without end), ``offset - |amplitude|`` of a sine, the sum
        of the terms' bounds of a sum. A stiffness schedule must keep it >= 0."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f'Profile.from_spec({self.spec!r})'

    @staticmethod
    def from_spec(spec: SpecLike) -> 'Profile':
        """Build a profile from a spec dict (see the module docstring), a number or a Profile."""
        if isinstance(spec, Profile):
            return spec
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            return _Constant({'type': 'constant', 'value': spec})
        if not isinstance(spec, Mapping):
            raise ValueError(f'profile spec must be a dict or a number, got {spec!r}')
        kind = spec.get('type')
        if kind not in _TYPES:
            raise ValueError(f'profile: unknown type {kind!r}; known: {sorted(_TYPES)}')
        return _TYPES[kind](dict(spec))


class _Constant(Profile):
    def __init__(self, spec: dict) -> None:
        _check_keys(spec, {'value'}, 'constant')
        self.value = _num(spec, 'value', where='constant')
        self.spec = {'type': 'constant', 'value': self.value}

    def __call__(self, t: float) -> float:
        return self.value

    def derivative(self, t: float) -> float:
        return 0.0

    def max_abs(self) -> float:
        return abs(self.value)

    def min_bound(self) -> float:
        return self.value


class _Steps(Profile):
    def __init__(self, spec: dict) -> None:
        _check_keys(spec, {'times', 'values', 'initial'}, 'steps')
        self.times, self.values = _times_values(spec, 'steps')
        self.initial = _num(spec, 'initial', 0.0, 'steps')
        self.spec = {'type': 'steps', 'times': self.times, 'values': self.values,
                     'initial': self.initial}

    def __call__(self, t: float) -> float:
        i = bisect.bisect_right(self.times, t)
        return self.initial if i == 0 else self.values[i - 1]

    def derivative(self, t: float) -> float:
        return 0.0

    def max_abs(self) -> float:
        return max(abs(v) for v in self.values + [self.initial])

    def min_bound(self) -> float:
        return min(self.values + [self.initial])


class _PiecewiseLinear(Profile):
    def __init__(self, spec: dict) -> None:
        _check_keys(spec, {'times', 'values'}, 'piecewise_linear')
        self.times, self.values = _times_values(spec, 'piecewise_linear')
        self.spec = {'type': 'piecewise_linear', 'times': self.times, 'values': self.values}

    def _segment(self, t: float) -> int:
        return bisect.bisect_right(self.times, t) - 1

    def __call__(self, t: float) -> float:
        i = self._segment(t)
        if i < 0:
            return self.values[0]
        if i >= len(self.times) - 1:
            return self.values[-1]
        t0, t1 = self.times[i], self.times[i + 1]
        v0, v1 = self.values[i], self.values[i + 1]
        return v0 + (v1 - v0) * (t - t0) / (t1 - t0)

    def derivative(self, t: float) -> float:
        i = self._segment(t)
        if i < 0 or i >= len(self.times) - 1:
            return 0.0
        return (self.values[i + 1] - self.values[i]) / (self.times[i + 1] - self.times[i])

    def max_abs(self) -> float:
        return max(abs(v) for v in self.values)

    def min_bound(self) -> float:
        return min(self.values)


class _Sine(Profile):
    def __init__(self, spec: dict) -> None:
        keys = {'offset', 'amplitude', 'freq_hz', 'phase', 'start', 'end'}
        _check_keys(spec, keys, 'sine')
        self.offset = _num(spec, 'offset', 0.0, 'sine')
        self.amplitude = _num(spec, 'amplitude', 1.0, 'sine')
        self.freq_hz = _num(spec, 'freq_hz', 1.0, 'sine')
        self.phase = _num(spec, 'phase', 0.0, 'sine')
        self.start = _num(spec, 'start', 0.0, 'sine')
        self.end = _num(spec, 'end', math.inf, 'sine')
        if self.freq_hz < 0.0:
            raise ValueError(f'profile sine: freq_hz must be >= 0, got {self.freq_hz}')
        if not self.end > self.start:
            raise ValueError(f'profile sine: end ({self.end}) must be > start ({self.start})')
        self._w = 2.0 * math.pi * self.freq_hz
        self.spec = {'type': 'sine', 'offset': self.offset, 'amplitude': self.amplitude,
                     'freq_hz': self.freq_hz, 'phase': self.phase, 'start': self.start,
                     'end': self.end}

    def __call__(self, t: float) -> float:
        if t < self.start or t > self.end:
            return self.offset
        return self.offset + self.amplitude * math.sin(self._w * (t - self.start) + self.phase)

    def derivative(self, t: float) -> float:
        if t < self.start or t >= self.end:
            return 0.0
        return self.amplitude * self._w * math.cos(self._w * (t - self.start) + self.phase)

    def max_abs(self) -> float:
        return abs(self.offset) + abs(self.amplitude)

    def min_bound(self) -> float:
        return self.offset - abs(self.amplitude)


class _Ramp(Profile):
    def __init__(self, spec: dict) -> None:
        _check_keys(spec, {'start', 'initial', 'end', 'final', 'slope'}, 'ramp')
        self.start = _num(spec, 'start', 0.0, 'ramp')
        self.initial = _num(spec, 'initial', 0.0, 'ramp')
        if ('slope' in spec) == ('final' in spec):
            raise ValueError("profile ramp: give exactly one of 'slope' or 'final' (with 'end')")
        if 'final' in spec:
            self.end = _num(spec, 'end', where='ramp')
            if math.isinf(self.end):
                raise ValueError("profile ramp: 'end' must be finite with 'final'")
            final = _num(spec, 'final', where='ramp')
            if not self.end > self.start:
                raise ValueError(f'profile ramp: end ({self.end}) must be > start ({self.start})')
            self.slope = (final - self.initial) / (self.end - self.start)
        else:
            self.slope = _num(spec, 'slope', where='ramp')
            self.end = _num(spec, 'end', math.inf, 'ramp')
            if not self.end > self.start:
                raise ValueError(f'profile ramp: end ({self.end}) must be > start ({self.start})')
        self.spec = {'type': 'ramp', 'start': self.start, 'initial': self.initial,
                     'slope': self.slope, 'end': self.end}

    def __call__(self, t: float) -> float:
        tc = min(max(t, self.start), self.end)
        return self.initial + self.slope * (tc - self.start)

    def derivative(self, t: float) -> float:
        return self.slope if self.start <= t < self.end else 0.0

    def max_abs(self) -> float:
        if self.slope == 0.0:
            return abs(self.initial)
        if math.isinf(self.end):
            return math.inf
        return max(abs(self.initial), abs(self(self.end)))

    def min_bound(self) -> float:
        if self.slope >= 0.0:
            return self.initial
        return -math.inf if math.isinf(self.end) else self(self.end)


class _Sum(Profile):
    def __init__(self, spec: dict) -> None:
        _check_keys(spec, {'terms'}, 'sum')
        terms = spec.get('terms')
        if not isinstance(terms, Sequence) or isinstance(terms, (str, bytes)) or not terms:
            raise ValueError(f"profile sum: 'terms' must be a non-empty list, got {terms!r}")
        self.terms = [Profile.from_spec(s) for s in terms]
        self.spec = {'type': 'sum', 'terms': [p.spec for p in self.terms]}

    def __call__(self, t: float) -> float:
        return sum(p(t) for p in self.terms)

    def derivative(self, t: float) -> float:
        return sum(p.derivative(t) for p in self.terms)

    def max_abs(self) -> float:
        return sum(p.max_abs() for p in self.terms)

    def min_bound(self) -> float:
        return sum(p.min_bound() for p in self.terms)


class _PaperEq15(Profile):
    """Paper eq. 15 [Nm]: 3 on [1, 2], 5 t - 15 on [3, 4], 0 elsewhere (closed intervals)."""

    def __init__(self, spec: dict) -> None:
        _check_keys(spec, set(), 'paper_eq15')
        self.spec = {'type': 'paper_eq15'}

    def __call__(self, t: float) -> float:
        if 1.0 <= t <= 2.0:
            return 3.0
        if 3.0 <= t <= 4.0:
            return 5.0 * t - 15.0
        return 0.0

    def derivative(self, t: float) -> float:
        return 5.0 if 3.0 <= t < 4.0 else 0.0

    def max_abs(self) -> float:
        return 5.0

    def min_bound(self) -> float:
        return 0.0


def _paper_eq16(spec: dict) -> Profile:
    _check_keys(spec, set(), 'paper_eq16')
    return _Steps(dict(PAPER_EQ16_SPEC))


_TYPES = {
    'constant': _Constant,
    'steps': _Steps,
    'piecewise_linear': _PiecewiseLinear,
    'sine': _Sine,
    'ramp': _Ramp,
    'sum': _Sum,
    'paper_eq15': _PaperEq15,
    'paper_eq16': _paper_eq16,
}


def paper_eq15() -> Profile:
    """The paper's external disturbance, eq. 15 [Nm]."""
    return Profile.from_spec({'type': 'paper_eq15'})


def paper_eq16_stiffness() -> Profile:
    """The paper's stiffness schedule, eq. 16 [N/m], held outside [1, 4] s (module docstring)."""
    return Profile.from_spec({'type': 'paper_eq16'})
