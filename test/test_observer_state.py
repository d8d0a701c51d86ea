"""The observer's state interface (core/observer/state.py): ``state()`` + ``last`` carry all
that one step hands the next, and ``load_state`` puts them back (what the batch path uses)."""

from __future__ import annotations

import numpy as np

from collab_joint_force.core.observer.contact import ContactParams
from collab_joint_force.core.dynamics import SingleJoint
from collab_joint_force.core.observer.momentum import MomentumObserver, ObserverParams

DT = 0.002
PARAMS = ObserverParams(bias_time_constant=0.5)
CONTACT = ContactParams(threshold=0.5, min_duration=0.004, release_duration=0.006)


def _inputs(n: int, seed: int) -> tuple:
    """A link held still with an external torque switched on and off: contacts come, go and
    are pending at different points of the run."""
    rng = np.random.default_rng(seed)
    model = SingleJoint()
    t = 1.0 + np.arange(n) * DT
    q = 0.3 + 1e-4 * rng.standard_normal((n, 1))
    qd = 1e-3 * rng.standard_normal((n, 1))
    ext = np.where((np.arange(n) // 37) % 2 == 1, 1.2, 0.0)[:, None]
    tau = float(model.gravity(0.3)) - ext + 0.05 * rng.standard_normal((n, 1))
    return t, q, qd, tau


def _make() -> MomentumObserver:
    return MomentumObserver(SingleJoint(), PARAMS, CONTACT)


def test_a_loaded_state_continues_exactly_as_the_original() -> None:
    t, q, qd, tau = _inputs(400, 1)
    ref = _make()
    flags, pending, releasing = [], [], []
    for x in zip(t, q, qd, tau):
        flags.append(bool(ref.step(*x).contact[0]))
        pending.append(bool(ref.detector.pending[0]))
        releasing.append(flags[-1] and ref.state().first_below[0] == ref.state().first_below[0])
    assert any(flags) and flags.count(True) < len(flags) - 40     # contacts come and go
    assert any(pending) and any(releasing)
    cuts = {0, 1, flags.index(True), 200}          # before the first sample, in contact
    cuts |= {k + 1 for k in range(len(t)) if pending[k] or releasing[k]}  # an event running
    for cut in sorted(cuts):
        a = _make()
        for k in range(cut):
            a.step(t[k], q[k], qd[k], tau[k])
        b = _make()
        b.load_state(a.state(), a.last)
        for k in range(cut, len(t)):
            ra, rb = a.step(t[k], q[k], qd[k], tau[k]), b.step(t[k], q[k], qd[k], tau[k])
            assert ra.status == rb.status and ra.note == rb.note, (cut, k)
            for f in ('r', 'contact', 'onset'):
                np.testing.assert_array_equal(getattr(ra, f), getattr(rb, f))


def test_the_exported_state_holds_the_detector_and_is_a_copy() -> None:
    t, q, qd, tau = _inputs(60, 2)
    obs = _make()
    for k in range(len(t)):
        obs.step(t[k], q[k], qd[k], tau[k])
    s = obs.state()
    contact, first_above, first_below = obs.detector.events()
    np.testing.assert_array_equal(s.contact, contact)
    np.testing.assert_array_equal(s.first_above, first_above)
    np.testing.assert_array_equal(s.first_below, first_below)
    s.r_raw[:] = 99.0
    s.contact[:] = ~s.contact
    assert obs.state().r_raw[0] != 99.0 and obs.state().contact[0] == contact[0]


def test_loading_a_state_without_events_leaves_the_detector_idle() -> None:
    """A state with no contact and nothing pending must give the detector's idle fast path,
    and one with a pending event must not (the idle flag is derived, never stale)."""
    t, q, qd, tau = _inputs(80, 3)
    a = _make()
    for k in range(len(t)):                        # ext on from sample 37: the first event
        a.step(t[k], q[k], qd[k], tau[k])
        if a.detector.busy.any():
            break
    assert a.detector.busy.any() and not a.detector.contact.any(), k   # pending, not yet
    b = _make()
    b.load_state(a.state(), a.last)
    assert b.detector.busy.any()
    fresh = _make()
    b.load_state(fresh.state(), fresh.last)
    assert not b.detector.busy.any() and b.state().stamp is None
