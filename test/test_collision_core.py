"""Collision as a surprise (issue 16): the residual detector and the law's expectation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core.observer.collision import CollisionDetector, surprise
from collab_joint_force.core.observer.contact import ContactParams

DT = 0.002
PARAMS = ContactParams(threshold=0.3, min_duration=0.004)


def _feed(det: CollisionDetector, t0: float, n: int, r: float, e: float | None) -> list:
    """``n`` samples of the estimate ``r``, each after the expectation ``e`` of the previous
    stamp (None: the controller is silent); returns the results."""
    out = []
    for k in range(n):
        t = t0 + k * DT
        if e is not None:
            det.expect(t - DT, np.array([e]))
        out.append(det.update(t, np.array([r])))
    return out


def test_surprise_rule() -> None:
    r = np.array([-3.9, -0.6, 0.5, 0.4, -0.4, np.nan])
    e = np.array([-2.9, -2.9, -2.9, 0.0, 0.0, -2.9])
    z = surprise(r, e)
    assert z[:5] == pytest.approx([1.0, 0.0, 0.5, 0.4, 0.4])  # on top / short / against
    assert math.isnan(z[5])
    assert surprise(np.array([3.9]), np.array([2.9]))[0] == pytest.approx(1.0)   # side -1


def test_push_on_top_is_a_collision_softening_is_not() -> None:
    det = CollisionDetector(1, PARAMS)
    res = _feed(det, 1.0, 200, -2.9, -2.9)
    assert not any(r.active[0] for r in res) and not res[-1].stale
    res = _feed(det, 1.4, 200, -0.6, -2.9)            # the surface softens: 2.3 Nm short
    assert not any(r.active[0] for r in res)
    res = _feed(det, 1.8, 10, -3.9, -2.9)             # 1 Nm on top of the tracked force
    first = next(i for i, r in enumerate(res) if r.active[0])
    assert first == 2                                  # min_duration 4 ms = 2 more samples
    assert res[first].changed and det.events == 1
    assert res[first].residual[0] == pytest.approx(-1.0)
    assert res[first].expected[0] == -2.9
    assert res[first].onset[0] == pytest.approx(1.8)
    res = _feed(det, 1.82, 10, -2.9, -2.9)             # gone: released below 0.15 Nm
    assert not res[0].active[0] and res[0].changed


def _ramp(det: CollisionDetector, t0: float, seconds: float, r0: float, r1: float,
          e: float) -> list:
    n = int(round(seconds / DT))
    out = []
    for k in range(n):
        t = t0 + k * DT
        det.expect(t - DT, np.array([e]))
        out.append(det.update(t, np.array([r0 + (r1 - r0) * (k + 1) / n])))
    return out


def test_slow_drift_along_the_contact_is_followed_a_collision_is_not() -> None:
    det = CollisionDetector(1, PARAMS, drift_rate=4.0)
    _feed(det, 0.0, 100, -2.9, -2.9)
    # a surface moving in: 0.6 Nm more over 0.3 s (2 Nm/s), then back
    res = _ramp(det, 0.2, 0.3, -2.9, -3.5, -2.9) + _ramp(det, 0.5, 0.3, -3.5, -2.9, -2.9)
    assert not any(r.active[0] for r in res)
    assert max(r.expected[0] for r in res) == -2.9          # followed: more expected
    assert min(r.expected[0] for r in res) < -3.3
    _feed(det, 0.8, 150, -2.9, -2.9)                        # the drift followed back to 0
    assert det.update(1.101, np.array([-2.9])).expected[0] == pytest.approx(-2.9)
    # the same 0.6 Nm at 40 Nm/s is a collision, and stays one for as long as it lasts
    res = _ramp(det, 1.2, 0.015, -2.9, -3.5, -2.9) + _feed(det, 1.215, 1000, -3.5, -2.9)
    active = [r.active[0] for r in res]
    assert active.index(True) < 10 and all(active[active.index(True):])
    det = CollisionDetector(1, PARAMS, drift_rate=0.0)       # off: the slow drift trips it
    _feed(det, 0.0, 100, -2.9, -2.9)
    assert any(r.active[0] for r in _ramp(det, 0.2, 0.3, -2.9, -3.5, -2.9))


def test_free_motion_is_two_sided_as_today() -> None:
    for r in (0.5, -0.5):
        det = CollisionDetector(1, PARAMS)
        assert _feed(det, 0.0, 5, r, 0.0)[-1].active[0]
    det = CollisionDetector(1, PARAMS)
    assert not _feed(det, 0.0, 50, 0.25, 0.0)[-1].active[0]


def test_a_spike_shorter_than_min_duration_is_no_collision() -> None:
    det = CollisionDetector(1, PARAMS)
    _feed(det, 0.0, 10, -2.9, -2.9)
    res = _feed(det, 0.02, 2, -4.0, -2.9) + _feed(det, 0.024, 10, -2.9, -2.9)
    assert not any(r.active[0] for r in res)


def test_stale_expectation_falls_back_to_the_estimate() -> None:
    det = CollisionDetector(1, PARAMS, timeout=0.02)
    res = _feed(det, 0.0, 5, -2.9, None)               # never an expectation: today's rule
    assert res[-1].stale and res[-1].active[0]
    det = CollisionDetector(1, PARAMS, timeout=0.02)
    res = _feed(det, 0.0, 100, -2.9, -2.9)
    assert not any(r.active[0] for r in res)
    res = _feed(det, 0.2, 20, -2.9, None)             # the controller is gone
    stale = [r.stale for r in res]
    assert stale.index(True) == 9     # 0.218: over 20 ms after the last expectation (0.196)
    assert res[-1].active[0] and res[-1].expected[0] == 0.0
    assert res[-1].residual[0] == pytest.approx(-2.9)


def test_bad_expectations_are_ignored() -> None:
    det = CollisionDetector(2, PARAMS)
    assert det.expect(1.0, np.array([-1.0, 0.0]))
    assert not det.expect(1.002, np.array([math.nan, 0.0]))
    assert not det.expect(1.002, np.array([1.0]))
    assert not det.expect(0.5, np.array([0.0, 0.0]))   # older than the one held
    assert det.expected_at(1.002)[0].tolist() == [-1.0, 0.0]
    with pytest.raises(ValueError):
        det.set_params(ContactParams(threshold=-1.0))


def _controller(side: float = 1.0):
    from collab_joint_force.core.law.controller import ImpedanceController
    from collab_joint_force.core.law.config import ImpedanceConfig
    c = ImpedanceController(ImpedanceConfig(), 1, 0.25, side)
    c.reset([0.29 * side])
    return c


def test_expectation_of_the_law() -> None:
    for side in (1.0, -1.0):
        c = _controller(side)
        q = 0.29 * side
        _, st = c.step(DT, q, 0.0, 0.0, False, 0.0, q)
        assert st.expected.tolist() == [0.0]          # free motion, no desired force
        _, st = c.step(DT, q, 0.0, 0.0, False, 2.0, q)
        assert st.expected[0] == pytest.approx(-side * 2.0)  # approach: a touch up to Fd
        # contact flagged at 0.5 Nm: restarts at the measured force, then follows Fd's ramp
        _, st = c.step(DT, q, 0.0, -side * 0.5, True, 2.0, q)
        assert -side * st.expected[0] == pytest.approx(0.5, abs=0.1)
        for _ in range(500):
            _, st = c.step(DT, q, 0.0, -side * 2.0, True, 2.0, q)
        assert -side * st.expected[0] == pytest.approx(2.0, abs=1e-3)


# ---------------------------------------------------------------- closed loop, offline
def _scenario(**doc):
    from collab_joint_force.scenarios.library import read_yaml
    from collab_joint_force.scenarios.spec import DEFAULTS_FILE, FILES, merge_defaults, parse
    base = read_yaml(FILES / DEFAULTS_FILE) or {}
    full = {'name': 'collision_test', 'duration': 4.0, 'desired_force': 2.9,
            'environment': {'stiffness': 10000.0},
            'nodes': {'impedance_controller': {'Kv': 50000.0}}, **doc}
    return parse(merge_defaults(full, base), 'collision test')


def _offline(sc) -> dict:
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.sweep.offline import run_offline
    metrics = dict(sc.metrics)
    return compute(run_offline(sc, sc.ours).series, metrics, 0.08)


def test_push_detected_within_30_ms_in_closed_loop() -> None:
    from collab_joint_force.scenarios.library import load
    m = _offline(load('collision_push_detect'))
    assert m['false_collisions'] == 0.0
    assert m['collision_detect_ms'] <= 30.0, m


@pytest.mark.parametrize('doc', [
    {'environment': {'stiffness': {'type': 'steps', 'times': [2.0], 'values': [2000.0],
                                   'initial': 10000.0}}},             # softening 10000 -> 2000
    {'desired_force': {'type': 'steps', 'times': [1.5, 2.5], 'values': [1.0, 2.9],
                       'initial': 2.9}},                              # Fd steps down and up
    {'desired_force': {'type': 'sine', 'offset': 2.9, 'amplitude': 1.0, 'freq_hz': 0.5,
                       'start': 1.0}},                                # the paper's 4.2 sine
], ids=['softening', 'fd_steps', 'fd_sine'])
def test_intended_changes_are_no_collision(doc: dict) -> None:
    m = _offline(_scenario(**doc))
    assert m['false_collisions'] == 0.0, m
    assert m['collision_residual_peak'] < 0.08, m
