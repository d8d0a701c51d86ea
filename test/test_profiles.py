"""Tests of collab_joint_force.core.sim.profiles (declarative time functions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core.sim.profiles import paper_eq15, paper_eq16_stiffness, Profile


def test_constant_and_bare_number() -> None:
    for spec in ({'type': 'constant', 'value': 3}, 3, 3.0):
        p = Profile.from_spec(spec)
        assert p(-5.0) == 3.0 and p(0.0) == 3.0 and p(1e6) == 3.0
        assert p.derivative(1.0) == 0.0 and p.max_abs() == 3.0
    p = Profile.from_spec({'type': 'constant', 'value': 1.0})
    assert Profile.from_spec(p) is p


def test_steps_piecewise_constant_with_initial() -> None:
    p = Profile.from_spec({'type': 'steps', 'times': [1.0, 2.0, 3.0],
                           'values': [10.0, 20.0, -30.0], 'initial': 5.0})
    expected = {0.0: 5.0, 0.999: 5.0, 1.0: 10.0, 1.5: 10.0, 2.0: 20.0, 2.999: 20.0,
                3.0: -30.0, 100.0: -30.0}
    for t, v in expected.items():
        assert p(t) == v, t
    assert p.derivative(1.5) == 0.0
    assert p.max_abs() == 30.0
    assert Profile.from_spec({'type': 'steps', 'times': [1.0], 'values': [2.0]})(0.0) == 0.0


def test_piecewise_linear_interpolates_and_holds() -> None:
    p = Profile.from_spec({'type': 'piecewise_linear', 'times': [0.0, 1.0, 3.0],
                           'values': [0.0, 2.0, -2.0]})
    assert p(-1.0) == 0.0 and p(10.0) == -2.0
    assert p(0.5) == pytest.approx(1.0, abs=1e-12)
    assert p(2.0) == pytest.approx(0.0, abs=1e-12)
    assert p.derivative(0.5) == pytest.approx(2.0) and p.derivative(2.0) == pytest.approx(-2.0)
    assert p.derivative(-1.0) == 0.0 and p.derivative(5.0) == 0.0
    assert p.max_abs() == 2.0


def test_sine_window_phase_and_derivative() -> None:
    p = Profile.from_spec({'type': 'sine', 'offset': 1.0, 'amplitude': 2.0, 'freq_hz': 0.5,
                           'phase': 0.0, 'start': 1.0, 'end': 5.0})
    assert p(0.0) == 1.0 and p(6.0) == 1.0          # offset outside the window
    assert p(1.0) == pytest.approx(1.0, abs=1e-12)  # phase measured from start
    assert p(1.5) == pytest.approx(3.0, abs=1e-12)  # quarter period (0.5 s) after start
    assert p(2.0) == pytest.approx(1.0, abs=1e-12)
    assert p(2.5) == pytest.approx(-1.0, abs=1e-12)
    t, eps = 2.3, 1e-6
    assert p.derivative(t) == pytest.approx((p(t + eps) - p(t - eps)) / (2 * eps), rel=1e-6)
    assert p.max_abs() == 3.0
    # defaults: unit amplitude, 1 Hz, forever
    q = Profile.from_spec({'type': 'sine'})
    assert q(0.25) == pytest.approx(1.0) and q(1e4 + 0.25) == pytest.approx(1.0, abs=1e-9)


def test_ramp_both_forms() -> None:
    a = Profile.from_spec({'type': 'ramp', 'start': 1.0, 'initial': 2.0, 'end': 3.0,
                           'final': 6.0})
    assert a(0.0) == 2.0 and a(2.0) == pytest.approx(4.0) and a(10.0) == pytest.approx(6.0)
    assert a.derivative(2.0) == pytest.approx(2.0) and a.derivative(4.0) == 0.0
    assert a.max_abs() == pytest.approx(6.0)
    b = Profile.from_spec({'type': 'ramp', 'start': 0.5, 'slope': -1.0})
    assert b(0.0) == 0.0 and b(2.5) == pytest.approx(-2.0)
    assert b.max_abs() == math.inf
    c = Profile.from_spec({'type': 'ramp', 'slope': 1.0, 'end': 2.0})
    assert c(5.0) == pytest.approx(2.0) and c.max_abs() == pytest.approx(2.0)


def test_sum_of_terms_and_spec_round_trip() -> None:
    spec = {'type': 'sum', 'terms': [0.2, {'type': 'sine', 'amplitude': 0.1, 'freq_hz': 2.0},
                                     {'type': 'ramp', 'slope': 1.0, 'end': 1.0}]}
    p = Profile.from_spec(spec)
    assert p(-1.0) == pytest.approx(0.2)  # sine (start 0) and ramp not yet started
    for t in np.linspace(0.0, 3.0, 31):
        exp = 0.2 + 0.1 * math.sin(4 * math.pi * t) + min(max(t, 0.0), 1.0)
        assert p(t) == pytest.approx(exp, abs=1e-12)
    assert p.max_abs() == pytest.approx(1.3)
    q = Profile.from_spec(p.spec)  # the normalized spec rebuilds the same function
    for t in np.linspace(-1.0, 3.0, 41):
        assert q(t) == p(t)


def test_paper_eq15_disturbance() -> None:
    p = paper_eq15()
    expected = {0.0: 0.0, 0.99: 0.0, 1.0: 3.0, 1.5: 3.0, 2.0: 3.0, 2.01: 0.0, 2.5: 0.0,
                3.0: 0.0, 3.5: 2.5, 4.0: 5.0, 4.01: 0.0, 10.0: 0.0}
    for t, v in expected.items():
        assert p(t) == pytest.approx(v, abs=1e-12), t
    assert p.derivative(3.5) == 5.0 and p.max_abs() == 5.0
    assert Profile.from_spec({'type': 'paper_eq15'})(1.5) == 3.0


def test_paper_eq16_stiffness_schedule_held_outside() -> None:
    p = paper_eq16_stiffness()
    expected = {0.0: 10000.0, 1.0: 10000.0, 1.999: 10000.0, 2.0: 8000.0, 2.999: 8000.0,
                3.0: 2000.0, 4.0: 2000.0, 10.0: 2000.0}
    for t, v in expected.items():
        assert p(t) == v, t
    assert p.max_abs() == 10000.0


def test_max_abs_bounds_samples() -> None:
    specs = [{'type': 'sine', 'offset': -1.0, 'amplitude': 0.5, 'freq_hz': 3.0},
             {'type': 'piecewise_linear', 'times': [0, 1, 2], 'values': [1, -4, 2]},
             {'type': 'paper_eq15'}, {'type': 'paper_eq16'}]
    ts = np.linspace(-1.0, 6.0, 7001)
    for spec in specs:
        p = Profile.from_spec(spec)
        assert max(abs(p(t)) for t in ts) <= p.max_abs() + 1e-12


def test_min_bound_bounds_samples_and_is_reached_where_exact() -> None:
    specs = [({'type': 'sine', 'offset': -1.0, 'amplitude': 0.5, 'freq_hz': 3.0}, True),
             ({'type': 'piecewise_linear', 'times': [0, 1, 2], 'values': [1, -4, 2]}, True),
             ({'type': 'steps', 'times': [2.0], 'values': [-5.0], 'initial': 1000.0}, True),
             ({'type': 'ramp', 'start': 1, 'initial': 3, 'end': 2, 'final': -2}, True),
             ({'type': 'sum', 'terms': [1.0, {'type': 'paper_eq15'}]}, True),
             ({'type': 'paper_eq16'}, True), (7.0, True)]
    ts = np.linspace(-1.0, 6.0, 7001)
    for spec, exact in specs:
        p = Profile.from_spec(spec)
        low = min(p(t) for t in ts)
        assert low >= p.min_bound() - 1e-12, spec
        assert not exact or low == pytest.approx(p.min_bound(), abs=1e-3), spec
    assert Profile.from_spec({'type': 'ramp', 'slope': -1.0}).min_bound() == -math.inf


def test_a_surface_refuses_a_stiffness_that_goes_negative() -> None:
    from collab_joint_force.core.sim.environment import Surface
    with pytest.raises(ValueError, match='stiffness must be >= 0 N/m at every time'):
        Surface(stiffness={'type': 'steps', 'times': [2.0], 'values': [-5.0],
                           'initial': 1000.0})
    Surface(stiffness={'type': 'paper_eq16'})


def test_numpy_inputs_accepted() -> None:
    p = Profile.from_spec({'type': 'steps', 'times': np.array([1.0, 2.0]),
                           'values': np.array([1.0, 2.0]), 'initial': np.float64(0.5)})
    assert p(1.5) == 1.0 and p(0.0) == 0.5


@pytest.mark.parametrize('spec, words', [
    ({'type': 'bogus'}, 'unknown type'),
    ({'value': 1.0}, 'unknown type'),
    ('3', 'dict or a number'),
    ({'type': 'steps', 'times': [1.0, 0.5], 'values': [1, 2]}, 'strictly increasing'),
    ({'type': 'steps', 'times': [1.0, 1.0], 'values': [1, 2]}, 'strictly increasing'),
    ({'type': 'piecewise_linear', 'times': [0, 1, 2], 'values': [1, 2]}, 'different lengths'),
    ({'type': 'steps', 'times': [], 'values': []}, 'must not be empty'),
    ({'type': 'steps', 'times': [0.0], 'values': [float('nan')]}, 'finite'),
    ({'type': 'constant', 'value': float('inf')}, 'finite'),
    ({'type': 'constant', 'value': 'three'}, 'must be a number'),
    ({'type': 'constant', 'value': True}, 'must be a number'),
    ({'type': 'constant'}, "missing required key 'value'"),
    ({'type': 'constant', 'value': 1.0, 'vlaue': 2.0}, 'unknown key'),
    ({'type': 'sine', 'freq': 2.0}, 'unknown key'),
    ({'type': 'sine', 'freq_hz': -1.0}, 'freq_hz must be >= 0'),
    ({'type': 'sine', 'start': 2.0, 'end': 1.0}, 'must be > start'),
    ({'type': 'ramp', 'slope': 1.0, 'final': 2.0, 'end': 1.0}, 'exactly one'),
    ({'type': 'ramp', 'final': 2.0}, "missing required key 'end'"),
    ({'type': 'ramp', 'start': 1.0, 'end': 1.0, 'final': 2.0}, 'must be > start'),
    ({'type': 'sum', 'terms': []}, 'non-empty list'),
    ({'type': 'sum', 'terms': [{'type': 'nope'}]}, 'unknown type'),
    ({'type': 'steps', 'times': 'abc', 'values': [1]}, 'list of numbers'),
    ({'type': 'paper_eq15', 'scale': 2.0}, 'unknown key'),
])
def test_bad_specs_raise_clear_value_error(spec: object, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        Profile.from_spec(spec)
