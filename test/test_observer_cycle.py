"""The observer's per-sample cycle (issue 22): one path, the same values as its parts.

``ObserverCycle.sample`` must give, bit for bit, what the separate cores gave the node, the
replay and the sweep before it existed (``MomentumObserver.step``, the any-joint flag, then
``CollisionDetector.update`` against the expectation handed in one sample late), on inputs
with gaps, resets, held and rejected samples; ``build_cycle`` builds it from a configuration
with one model.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional

import numpy as np
import pytest

from collab_joint_force.core.dynamics import SingleJoint, TwoLinkPlanar
from collab_joint_force.core.observer.collision import CollisionDetector
from collab_joint_force.core.observer.contact import ContactParams
from collab_joint_force.core.observer.cycle import ObserverCycle, ResidualFloor
from collab_joint_force.core.observer.momentum import MomentumObserver, ObserverParams
from collab_joint_force.params import node_config
from collab_joint_force.schemas import observer as schema

CONTACT = ContactParams(threshold=0.3, min_duration=0.004)


def _inputs(n: int, N: int, seed: int) -> tuple:
    """Samples with contacts, repeated / reordered stamps, gaps and non-finite values."""
    rng = np.random.default_rng(seed)
    steps = rng.choice([0.002, 0.0, -0.001, 0.1, 0.0020000001], N, p=[.85, .04, .03, .03, .05])
    t = 5.0 + np.cumsum(steps)
    q = 0.3 + 1e-3 * rng.standard_normal((N, n))
    qd = 0.2 * rng.standard_normal((N, n))
    tau = rng.normal(0, 0.05, (N, n))
    for start in range(40, N, 300):
        tau[start:start + 120] += rng.uniform(0.4, 2.0, n) * rng.choice([-1, 1], n)
    bad = rng.random((N, n)) < 0.01
    tau[bad] = np.nan
    t[rng.random(N) < 0.01] = np.inf
    e = np.where(rng.random((N, n)) < 0.5, 0.0, rng.normal(0, 1.0, (N, n)))
    return t, q, qd, tau, e


def _same(a: Any, b: Any) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _parts(model: Any, params: ObserverParams) -> tuple:
    return (MomentumObserver(model, params, CONTACT),
            CollisionDetector(model.n, CONTACT, 0.25, 6.0))


@pytest.mark.parametrize('model,params', [
    (SingleJoint(), ObserverParams()),
    (SingleJoint(), ObserverParams(order=1, reset_mode='zero', bias_time_constant=0.5)),
    (TwoLinkPlanar(), ObserverParams(Ka=[2000.0, 3000.0], Kb=[0.045, 0.04],
                                     friction_fc=0.2, friction_fv=0.1)),
])
def test_sample_is_the_parts_in_order(model: Any, params: ObserverParams) -> None:
    t, q, qd, tau, e = _inputs(model.n, 3000, 7)
    obs, col = _parts(model, params)
    cyc = ObserverCycle(*_parts(model, params))
    last: Optional[bool] = None
    statuses = set()
    for k in range(len(t)):
        res = obs.step(t[k], q[k], qd[k], tau[k])
        s = cyc.sample(t[k], q[k], qd[k], tau[k])
        statuses.add(s.status)
        assert (s.status, s.note) == (res.status, res.note)
        exp_before = col.expected_at(t[k])[0].copy()
        assert _same(s.expected, exp_before)
        if res.status in ('held', 'rejected'):
            assert s.r is None and s.collision is None and not s.contact_changed
            assert s.contact == bool(last)
        else:
            ref = col.update(t[k], res.r)
            flag = bool(res.contact.any())
            assert _same(s.r, res.r) and s.contact == flag
            assert s.contact_changed == (flag != last)
            last = flag
            for f in ('active', 'residual', 'expected', 'surprise', 'onset'):
                assert _same(getattr(s.collision, f), getattr(ref, f)), f
            assert (s.collision.changed, s.collision.stale) == (ref.changed, ref.stale)
            # the controller's answer arrives before the next sample (one cycle late)
            col.expect(t[k], e[k])
            assert cyc.expect(t[k], e[k]) is True
    assert {'init', 'ok', 'reset', 'held', 'rejected'} <= statuses
    assert _same(obs.state().r_raw, cyc.observer.state().r_raw)
    assert col.events == cyc.collision.events > 0


def test_r_is_a_copy_and_first_estimate_is_a_change() -> None:
    cyc = ObserverCycle(*_parts(SingleJoint(), ObserverParams()))
    s = cyc.sample(1.0, [0.0], [0.0], [0.0])
    assert s.status == 'init' and s.contact_changed and not s.contact
    s.r[0] = 99.0
    assert cyc.observer.last.r[0] != 99.0
    assert not cyc.sample(1.002, [0.0], [0.0], [0.0]).contact_changed
    held = cyc.sample(1.002, [0.0], [0.0], [0.0])
    assert held.status == 'held' and held.r is None and held.collision is None


def test_joint_counts_must_agree() -> None:
    with pytest.raises(ValueError, match='joints'):
        ObserverCycle(MomentumObserver(SingleJoint()), CollisionDetector(2))


def test_residual_floor() -> None:
    f = ResidualFloor(buckets=2)
    assert math.isnan(f.peak)
    f.add(0.0, np.array([0.1]))
    f.add(0.5, np.array([-0.3]))
    f.add(1.0, np.array([0.2]))
    assert f.peak == 0.3 and len(f) == 2
    f.add(2.0, np.array([0.05]))
    assert f.peak == 0.2


def _cfg(**over: Any) -> dict:
    return node_config(schema.SCHEMA, schema.validate, over)


def test_build_cycle_builds_one_model(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: List[Any] = []
    real = schema.build_model
    monkeypatch.setattr(schema, 'build_model', lambda cfg: calls.append(1) or real(cfg))
    cyc = schema.build_cycle(_cfg(load_mass=0.7, collision_threshold=0.2,
                                  expected_timeout=0.1, collision_drift_rate=3.0),
                             identify=True)
    assert len(calls) == 1
    assert cyc.observer.model == SingleJoint(mass=0.7)
    assert cyc.identifier is not None
    assert (cyc.collision.timeout, cyc.collision.drift_rate) == (0.1, 3.0)
    assert float(cyc.collision.detector.limits.threshold[0]) == 0.2
    assert schema.build_cycle(_cfg()).identifier is None
    two = schema.build_cycle(_cfg(model='two_link', joint_names=['a', 'b']), identify=True)
    assert two.n == 2 and two.collision.n == 2 and two.identifier is None


def test_continuous_proposal_is_handed_out_at_its_period() -> None:
    cfg = _cfg(identify_continuous=True, load_mass=0.2)
    cyc = schema.build_cycle(cfg, identify=True)
    true = SingleJoint(mass=0.6)
    proposals = []
    for k in range(4000):
        t = 1.0 + 0.002 * k
        q = np.array([0.8 * math.sin(2.0 * t)])
        qd = np.array([1.6 * math.cos(2.0 * t)])
        qdd = np.array([-3.2 * math.sin(2.0 * t)])
        tau = true.inertia(q) @ qdd + true.gravity(q)
        s = cyc.sample(t, q, qd, tau)
        if s.proposal is not None:
            proposals.append((t, s.proposal))
    assert proposals, 'continuous mode proposed nothing'
    times = [p[0] for p in proposals]
    assert all(b - a >= 0.5 - 1e-9 for a, b in zip(times, times[1:]))
    assert abs(proposals[-1][1][0] - 0.6) < 0.2
