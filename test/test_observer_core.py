"""Momentum observers and contact detection (core/observer/momentum.py, core/observer/contact.py).

The link is simulated here (RK4, substeps <= 0.2 ms, torque evaluated continuously like a
sensor; external / PD torques held per substep) and sampled at 2 ms unless stated.
"""

import math

import numpy as np
import pytest

from collab_joint_force.core.observer.contact import ContactDetector, ContactParams
from collab_joint_force.core.dynamics import SingleJoint, TwoLinkPlanar
from collab_joint_force.core.observer.momentum import (MomentumObserver, ObserverParams,
                                                       check_gains, second_order_transition)

DT = 0.002
FREE = SingleJoint(gravity_on=False)
JOINT = SingleJoint()


def simulate(model, stamps, q0, qd0, tau_fn, ext_fn, fric_fn=None, h=2e-4):
    """Integrate M q'' + C q' + G = tau + tau_ext - tau_f; return q, qd, tau at ``stamps``."""
    q, qd = np.array(q0, float), np.array(qd0, float)

    def acc(t, q, qd, ext):
        rhs = tau_fn(t, q, qd) + ext - model.coriolis(q, qd) @ qd - model.gravity(q)
        if fric_fn is not None:
            rhs = rhs - fric_fn(qd)
        return np.linalg.solve(model.inertia(q), rhs)

    qs, qds, taus = [q.copy()], [qd.copy()], [tau_fn(stamps[0], q, qd)]
    for t0, t1 in zip(stamps[:-1], stamps[1:]):
        steps = max(1, math.ceil((t1 - t0) / h - 1e-9))
        hh = (t1 - t0) / steps
        for i in range(steps):
            t = t0 + i * hh
            ext = ext_fn(t + 0.5 * hh)
            k1q, k1v = qd, acc(t, q, qd, ext)
            k2q = qd + 0.5 * hh * k1v
            k2v = acc(t + hh / 2, q + 0.5 * hh * k1q, k2q, ext)
            k3q = qd + 0.5 * hh * k2v
            k3v = acc(t + hh / 2, q + 0.5 * hh * k2q, k3q, ext)
            k4q, k4v = qd + hh * k3v, acc(t + hh, q + hh * k3q, qd + hh * k3v, ext)
            q = q + hh / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            qd = qd + hh / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        qs.append(q.copy())
        qds.append(qd.copy())
        taus.append(tau_fn(t1, q, qd))
    return np.array(qs), np.array(qds), np.array(taus)


def run(obs, stamps, q, qd, tau):
    res = [obs.step(t, a, b, c) for t, a, b, c in zip(stamps, q, qd, tau)]
    return np.array([x.r for x in res]), res


def continuous_step(t, Ka, Kb, amp=1.0):
    """Unit-gain r'' + Ka Kb r' + Ka r = Ka amp 1(t), from rest, closed form."""
    t = np.asarray(t, float)
    a = 0.5 * Ka * Kb
    disc = a * a - Ka
    if abs(disc) < 1e-12 * Ka:
        wn = math.sqrt(Ka)
        return amp * (1 - (1 + wn * t) * np.exp(-wn * t))
    s = np.sqrt(complex(disc))
    l1, l2 = -a + s, -a - s
    y = 1 + (l2 * np.exp(l1 * t) - l1 * np.exp(l2 * t)) / (l1 - l2)
    return amp * y.real


def pd_hold(model, q_ref, kp=50.0, kd=2.0, freq=0.0, amp=0.0):
    def tau(t, q, qd):
        ref = q_ref + amp * np.sin(2 * np.pi * freq * t)
        ref_d = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t)
        return kp * (ref - q) + kd * (ref_d - qd) + model.gravity(q)
    return tau


def step_ext(t_on, value, t_off=np.inf):
    value = np.atleast_1d(np.asarray(value, float))
    return lambda t: value * (t_on <= t < t_off)


# ---------------------------------------------------------------- discretization / step


@pytest.mark.parametrize('Ka,Kb,dt', [(2000.0, 0.045, 0.002), (2000.0, 2 / math.sqrt(2000), 1e-3),
                                      (2000.0, 0.025, 0.002), (1e6, 2e-3, 1e-3),
                                      (50.0, 1.0, 0.01)])
def test_step_response_matches_continuous(Ka, Kb, dt):
    """Free link, tau = 0, tau_ext = 3 Nm from t = 0: p = 3 t exactly; tolerance 1e-9 Nm."""
    obs = MomentumObserver(FREE, ObserverParams(Ka=Ka, Kb=Kb, dt_nominal=dt))
    m = FREE.link_inertia
    t = np.arange(0, int(round(3.0 / dt)) + 1) * dt
    r, res = run(obs, t, np.zeros((t.size, 1)), (3 * t / m)[:, None], np.zeros((t.size, 1)))
    assert res[0].status == 'init' and all(x.status == 'ok' for x in res[1:])
    np.testing.assert_allclose(r[:, 0], continuous_step(t, Ka, Kb, 3.0), rtol=0, atol=1e-9)


def test_default_gains_no_overshoot_and_exact_steady_state():
    p = ObserverParams()
    zeta = p.Kb * math.sqrt(p.Ka) / 2
    assert 1.0 <= zeta <= 1.05
    obs = MomentumObserver(FREE, p)
    t = np.arange(0, 1501) * DT
    r, _ = run(obs, t, np.zeros((t.size, 1)), (3 * t / FREE.link_inertia)[:, None],
               np.zeros((t.size, 1)))
    assert r.max() <= 3.0 * 1.02
    assert abs(r[-1, 0] - 3.0) < 1e-9
    settle = t[np.argmax(np.abs(r[:, 0] - 3.0) < 0.06)]       # 2 % band
    assert 0.10 < settle < 0.16


def test_first_order_step_response():
    obs = MomentumObserver(FREE, ObserverParams(order=1, K1=50.0))
    t = np.arange(0, 1001) * DT
    r, res = run(obs, t, np.zeros((t.size, 1)), (3 * t / FREE.link_inertia)[:, None],
                 np.zeros((t.size, 1)))
    np.testing.assert_allclose(r[:, 0], 3 * (1 - np.exp(-50 * t)), atol=1e-9)


def test_transition_stable_and_finite_for_extreme_gains_and_dt():
    ka = np.array([1e-3, 2000.0, 2000.0, 1e6, 1e8, 2000.0])
    kb = np.array([1e3, 0.045, 0.02, 2e-3, 1e-2, 2 / math.sqrt(2000)])
    for dt in (1e-9, 1e-4, 2e-3, 0.05, 10.0, 1e4):
        phi = np.array(second_order_transition(ka, kb, dt))        # (4, n)
        assert np.isfinite(phi).all()
        eig = np.array([np.linalg.eigvals(phi[:, i].reshape(2, 2)) for i in range(ka.size)])
        assert np.all(np.abs(eig) < 1.0 + 1e-12)


# ---------------------------------------------------------------- simulated joints


@pytest.mark.parametrize('order', [2, 1])
def test_single_joint_noisy_plateau(order):
    """PD-held joint under gravity, 3 Nm on [1, 2] s; noise q 1e-4 rad, qd 2e-3 rad/s,
    tau 0.01 Nm. Plateau [1.3, 2.0] s error < 0.05 Nm; free phases |r| < 0.05 Nm."""
    t = np.arange(0, 1251) * DT
    q, qd, tau = simulate(JOINT, t, [0.3], [0.0], pd_hold(JOINT, 0.3), step_ext(1.0, 3.0, 2.0))
    rng = np.random.default_rng(1)
    q = q + 1e-4 * rng.standard_normal(q.shape)
    qd = qd + 2e-3 * rng.standard_normal(qd.shape)
    tau = tau + 0.01 * rng.standard_normal(tau.shape)
    r, res = run(MomentumObserver(JOINT, ObserverParams(order=order)), t, q, qd, tau)
    plateau = (t >= 1.3) & (t < 2.0)
    assert np.abs(r[plateau, 0] - 3.0).max() < 0.05
    free = ((t > 0.3) & (t < 1.0)) | (t > 2.3)
    assert np.abs(r[free, 0]).max() < 0.05
    assert not any(x.contact[0] for x, tt in zip(res, t) if tt < 1.0)


def test_two_link_converges_on_both_joints():
    """PD tracking of a 1 Hz motion with gravity compensation, tau_ext = (2, -1) Nm from
    0.6 s: within 0.2 s (settling ~0.13 s) both estimates are within 0.05 Nm."""
    arm = TwoLinkPlanar()

    def tau_fn(t, q, qd):
        w = 2 * np.pi
        ref = np.array([0.4, 0.8]) + 0.5 * np.sin(w * t) * np.array([1.0, -1.0])
        ref_d = 0.5 * w * np.cos(w * t) * np.array([1.0, -1.0])
        return 60 * (ref - q) + 3 * (ref_d - qd) + arm.gravity(q)

    t = np.arange(0, 651) * DT
    ext = np.array([2.0, -1.0])
    q, qd, tau = simulate(arm, t, [0.4, 0.8], [np.pi, -np.pi], tau_fn, step_ext(0.6, ext))
    assert np.abs(qd).max() > 2.0                 # Coriolis terms matter
    r, _ = run(MomentumObserver(arm), t, q, qd, tau)
    before = (t > 0.2) & (t < 0.6)
    assert np.abs(r[before]).max() < 0.01
    after = t >= 0.8
    assert np.abs(r[after] - ext).max() < 0.05
    assert np.abs(r[t >= 1.0] - ext).max() < 1e-3
    cont = continuous_step(np.maximum(t - 0.6, 0), 2000.0, 0.045)[:, None] * ext
    cont[t < 0.6] = 0.0
    assert np.abs(r - cont)[t > 0.2].max() < 5e-3   # the filter's own step response, both joints


def test_jittery_dt_accurate():
    """Stamps with dt ~ U(1.5, 2.5) ms; 3 Nm steps on at a sample stamp: matches the
    continuous response within 1e-3 Nm throughout, plateau within 1e-3 Nm."""
    rng = np.random.default_rng(7)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(1.5e-3, 2.5e-3, 700))])
    t_on = t[300]
    q, qd, tau = simulate(JOINT, t, [0.3], [0.0], pd_hold(JOINT, 0.3), step_ext(t_on, 3.0))
    p = ObserverParams()
    r, res = run(MomentumObserver(JOINT, p), t, q, qd, tau)
    assert all(x.status == 'ok' for x in res[1:])
    expect = np.where(t >= t_on, continuous_step(np.maximum(t - t_on, 0), p.Ka, p.Kb, 3.0), 0)
    assert np.abs(r[:, 0] - expect).max() < 1e-3
    assert np.abs(r[t > t_on + 0.3, 0] - 3.0).max() < 1e-3


# ---------------------------------------------------------------- hold / reset / reject


def _running_observer():
    obs = MomentumObserver(FREE)
    for k in range(100):
        obs.step(k * DT, [0.0], [3 * k * DT / FREE.link_inertia], [0.0])
    return obs, 99 * DT


def _same_state(a, b):
    assert a.stamp == b.stamp
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize('dt', [0.0, -1e-3, -0.04])
def test_non_increasing_stamp_holds(dt):
    obs, t = _running_observer()
    before, last = obs.state(), obs.last
    res = obs.step(t + dt, [0.1], [5.0], [1.0])
    assert res.status == 'held'
    np.testing.assert_array_equal(res.r, last.r)
    _same_state(before, obs.state())


@pytest.mark.parametrize('bad', ['q', 'qd', 'tau', 'stamp'])
def test_non_finite_input_rejected(bad):
    obs, t = _running_observer()
    before, last = obs.state(), obs.last
    args = {'stamp': t + DT, 'q': [0.0], 'qd': [1.0], 'tau': [0.0]}
    args[bad] = math.nan if bad == 'stamp' else [math.inf if bad == 'tau' else math.nan]
    res = obs.step(args['stamp'], args['q'], args['qd'], args['tau'])
    assert res.status == 'rejected' and 'non-finite' in res.note
    np.testing.assert_array_equal(res.r, last.r)
    _same_state(before, obs.state())
    assert obs.step(t + DT, [0.0], [3 * (t + DT) / FREE.link_inertia], [0.0]).status == 'ok'


def test_long_gap_resets_with_flag_and_recovers():
    obs, t = _running_observer()
    r_before = obs.last.r.copy()
    t2 = t + 0.5                                  # > max_gap = 0.05 s
    res = obs.step(t2, [0.0], [3 * t2 / FREE.link_inertia], [0.0])
    assert res.status == 'reset' and 'gap' in res.note
    np.testing.assert_allclose(res.r, r_before)   # reset_mode 'hold'
    for k in range(1, 400):
        tk = t2 + k * DT
        res = obs.step(tk, [0.0], [3 * tk / FREE.link_inertia], [0.0])
    assert res.status == 'ok' and abs(res.r[0] - 3.0) < 1e-6
    assert obs.step(tk - 1.0, [0.0], [0.0], [0.0]).status == 'reset'   # clock went back
    zero = MomentumObserver(FREE, ObserverParams(reset_mode='zero'))
    zero.step(0.0, [0.0], [0.0], [0.0])
    zero.step(DT, [0.0], [1.0], [0.0])
    assert zero.step(1.0, [0.0], [1.0], [0.0]).r[0] == 0.0


# ---------------------------------------------------------------- gains


def continuation(r0, rdot0, d, Ka, Kb, n):
    """The second-order observer's next ``n`` samples from ``r(0) = r0``, ``r'(0) = rdot0``
    with ``d`` held, exact (``x = (e, r)``, ``e = Kb r + r' / Ka``, ``x* = (Kb d, d)``)."""
    p11, p12, p21, p22 = (float(x) for x in second_order_transition(np.array(Ka),
                                                                    np.array(Kb), DT))
    e, r, out = Kb * r0 + rdot0 / Ka, r0, []
    for _ in range(n):
        de, dr = e - Kb * d, r - d
        e, r = Kb * d + p11 * de + p12 * dr, d + p21 * de + p22 * dr
        out.append(r)
    return np.array(out)


def _mid_transient(obs_params=ObserverParams(), n=181):
    """A 3 Nm step at 0.3 s on a PD-held link; the change comes 20 ms later (sample 160),
    where r' is ~50 Nm/s: a change that lost r' would show at once."""
    t = np.arange(0, n) * DT
    q, qd, tau = simulate(JOINT, t, [0.3], [0.0], pd_hold(JOINT, 0.3), step_ext(0.3, 3.0))
    ref, obs = MomentumObserver(JOINT, obs_params), MomentumObserver(JOINT, obs_params)
    for k in range(161):
        a = ref.step(t[k], q[k], qd[k], tau[k])
        obs.step(t[k], q[k], qd[k], tau[k])
    rest = [(t[k], q[k], qd[k], tau[k]) for k in range(161, n)]
    return ref, obs, a, rest


@pytest.mark.parametrize('change', [dict(Ka=8000.0, Kb=2.2 / math.sqrt(8000)),
                                    dict(Ka=500.0, Kb=0.1), dict(Kb=0.06), dict(order=1)])
def test_gain_change_mid_transient_is_bumpless(change):
    """r and r' continue across a gain change: the samples after it are the new observer's
    exact response from (r, r') at the change (1e-3 Nm: the quadrature of the sampled
    torque gives 4e-5; resetting r' misses by 0.19-0.6 Nm)."""
    ref, obs, a, rest = _mid_transient()
    st = ref.state()
    rdot = 2000.0 * (st.e[0] - 0.045 * st.r_raw[0])
    assert rdot > 40.0, 'not mid-transient'
    obs.set_gains(**change)
    np.testing.assert_array_equal(obs.r, a.r)
    got = np.array([obs.step(*x).r[0] for x in rest[:10]])
    if change.get('order') == 1:   # first order keeps r; its r' = K1 (d - r) follows K1
        want = 3.0 + (a.r[0] - 3.0) * np.exp(-50.0 * DT * np.arange(1, 11))
    else:
        want = continuation(a.r[0], rdot, 3.0, change.get('Ka', 2000.0),
                            change.get('Kb', 0.045), 10)
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-3)


def test_reconfigure_mid_transient_follows_the_unchanged_observer():
    """A whole reconfiguration (here max_gap) keeps r and r': the estimate goes on exactly as
    the unchanged observer's."""
    ref, obs, a, rest = _mid_transient()
    obs.reconfigure(ObserverParams(max_gap=0.1))
    got = np.array([obs.step(*x).r[0] for x in rest[:10]])
    want = np.array([ref.step(*x).r[0] for x in rest[:10]])
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)


def test_order_switch_first_to_second_is_bumpless():
    """First order 20 ms into a step (r' = K1 (d - r), ~55 Nm/s) switched to second: the
    second-order observer's response from that r and r'."""
    ref, obs, a, rest = _mid_transient(ObserverParams(order=1), n=501)
    rdot = 50.0 * (3.0 - a.r[0])
    assert rdot > 40.0, 'not mid-transient'
    obs.set_gains(order=2)
    got = np.array([obs.step(*x).r[0] for x in rest])
    np.testing.assert_allclose(got[:10], continuation(a.r[0], rdot, 3.0, 2000.0, 0.045, 10),
                               rtol=0.0, atol=1e-3)
    assert abs(got[-1] - 3.0) < 0.01


def test_set_gains_rejects_and_keeps_old():
    obs = MomentumObserver(JOINT)
    with pytest.raises(ValueError, match='Ka must be > 0'):
        obs.set_gains(Ka=-1.0)
    assert obs.params.Ka == 2000.0


def test_check_gains():
    assert check_gains(2000.0, 0.045, 50.0, 2, 0.002) == []
    assert check_gains(2000.0, 0.045, 50.0, 1, 0.001) == []
    assert check_gains(2.5e5, 2 / 500, 50.0, 2, 0.002) == []          # far above 2000
    assert any('Ka must be > 0' in s and '0' in s for s in check_gains(0.0, 0.045, 50, 2))
    assert any('Ka must be > 0' in s for s in check_gains(-5.0, 0.045, 50, 2))
    assert any('finite' in s for s in check_gains(math.nan, 0.045, 50, 2))
    assert any('Kb must be finite' in s for s in check_gains(2000, math.inf, 50, 2))
    (why,) = check_gains(1e6, 2e-3, 50.0, 2, 0.002)
    assert 'accuracy limit 1' in why and '250000' in why
    (why,) = check_gains(2000.0, 0.01, 50.0, 2, 0.002)                # zeta 0.22
    assert '[0.5, 20]' in why
    (why,) = check_gains(2000.0, 0.045, 1000.0, 1, 0.002)
    assert 'K1' in why and '500' in why
    assert any('K1 must be > 0' in s for s in check_gains(2000, 0.045, 0.0, 1))
    assert 'order' in check_gains(2000, 0.045, 50, 3)[0]
    assert check_gains([2000.0, 4000.0], [0.045, 0.04], 50.0) == []
    with pytest.raises(ValueError):
        MomentumObserver(JOINT, ObserverParams(Ka=math.nan))


# ---------------------------------------------------------------- contact detection


def _feed(det, values, dt=DT):
    return [det.update(k * dt, np.atleast_1d(v)) for k, v in enumerate(values)]


def test_contact_threshold_min_duration_and_onset():
    det = ContactDetector(1, ContactParams(threshold=0.3, min_duration=0.004))
    out = _feed(det, [0.0, 0.29, 0.29, 0.31, 0.35, 0.4, 0.5, 0.5])
    flags = [bool(c[0]) for c, _ in out]
    assert flags == [False] * 5 + [True] * 3          # above at k=3, 4 ms later (k=5)
    assert out[-1][1][0] == pytest.approx(3 * DT)     # onset: first crossing
    assert math.isnan(out[4][1][0])


def test_contact_spike_does_not_flag():
    det = ContactDetector(1, ContactParams(min_duration=0.003))
    out = _feed(det, [0.0, 2.0, 0.0, 0.0, -2.0, 0.1, 0.0])
    assert not any(c[0] for c, _ in out)
    instant = ContactDetector(1, ContactParams(min_duration=0.0))
    assert _feed(instant, [0.0, 2.0])[1][0][0]


def test_contact_hysteresis_and_release_duration():
    det = ContactDetector(1, ContactParams(threshold=0.3, release_ratio=0.5, min_duration=0.0))
    out = _feed(det, [0.5, 0.25, 0.16, 0.2, 0.14, 0.31])
    assert [bool(c[0]) for c, _ in out] == [True, True, True, True, False, True]
    assert out[-1][1][0] == pytest.approx(5 * DT)      # new event, new onset
    slow = ContactDetector(1, ContactParams(min_duration=0.0, release_duration=0.004))
    out = _feed(slow, [0.5, 0.1, 0.1, 0.2, 0.1, 0.1, 0.1])
    assert [bool(c[0]) for c, _ in out] == [True] * 6 + [False]


def test_contact_vectorized_per_joint():
    det = ContactDetector(3, ContactParams(threshold=[0.3, 0.3, 1.0], min_duration=0.002))
    for k, v in enumerate([[0.5, 0.0, 0.5], [0.5, -0.5, 0.5], [0.5, -0.5, 0.5]]):
        contact, onset = det.update(k * DT, np.array(v))
    assert contact.tolist() == [True, True, False]
    np.testing.assert_allclose(onset[:2], [0.0, DT])
    assert math.isnan(onset[2])


def test_observer_contact_onset_in_simulation():
    t = np.arange(0, 751) * DT
    q, qd, tau = simulate(JOINT, t, [0.3], [0.0], pd_hold(JOINT, 0.3), step_ext(1.0, 3.0))
    r, res = run(MomentumObserver(JOINT), t, q, qd, tau)
    first = np.argmax(np.abs(r[:, 0]) > 0.3)
    assert 1.005 < t[first] < 1.02                    # 0.3 Nm of 3 Nm after ~12 ms
    assert not res[first + 1].contact[0] and res[first + 2].contact[0]   # 4 ms min duration
    assert res[-1].contact[0] and res[-1].onset[0] == pytest.approx(t[first])


# ---------------------------------------------------------------- friction and bias


FC, FV, VEPS = 0.5, 0.2, 0.005


def _friction_run(**fric):
    t = np.arange(0, 1501) * DT

    def true_friction(v):
        return FC * np.tanh(v / VEPS) + FV * v

    q, qd, tau = simulate(JOINT, t, [0.3], [0.6 * 2 * np.pi * 0.8],
                          pd_hold(JOINT, 0.3, kp=80, kd=3, freq=0.8, amp=0.6),
                          step_ext(0.0, 0.0), true_friction)
    assert np.abs(qd).max() > 2.5
    return run(MomentumObserver(JOINT, ObserverParams(**fric)), t, q, qd, tau)


def test_friction_reads_as_contact_without_compensation():
    r, res = _friction_run()
    assert np.abs(r[250:, 0]).max() > 0.4
    assert any(x.contact[0] for x in res)


@pytest.mark.parametrize('err', [0.9, 1.1])
def test_friction_compensation_with_10pct_model_error(err):
    r, res = _friction_run(friction_fc=FC * err, friction_fv=FV * (2 - err),
                           friction_v_eps=0.01)
    assert np.abs(r[250:, 0]).max() < 0.2
    assert not any(x.contact[0] for x in res)


def test_bias_rezeroes_only_without_contact():
    """Model 0.2 Nm gravity error, bias time constant 0.3 s: free estimate re-zeroes, then a
    3 Nm contact is held (bias frozen) within 0.05 Nm over its whole 1.5 s plateau."""
    t = np.arange(0, 2001) * DT
    wrong = SingleJoint(mass=JOINT.mass + 0.2 / (9.81 * JOINT.length * math.cos(0.3)))
    q, qd, tau = simulate(JOINT, t, [0.3], [0.0], pd_hold(JOINT, 0.3), step_ext(2.0, 3.0))
    raw, _ = run(MomentumObserver(wrong), t, q, qd, tau)
    assert abs(raw[999, 0] - 0.2) < 0.01
    r, res = run(MomentumObserver(wrong, ObserverParams(bias_time_constant=0.3)), t, q, qd, tau)
    assert abs(r[999, 0]) < 0.01
    plateau = (t > 2.3)
    assert np.abs(r[plateau, 0] - 3.0).max() < 0.05 and all(
        x.contact[0] for x, p in zip(res, plateau) if p)


def test_scalar_and_vector_transition_agree():
    from collab_joint_force.core.observer.momentum import second_order_transition_scalar
    ka = np.array([2000.0, 2000.0, 1e6, 50.0, 2000.0])
    kb = np.array([0.045, 0.025, 2e-3, 1.0, 2 / math.sqrt(2000)])
    for dt in (1e-6, 1e-3, 2e-3, 0.05):
        vec = np.array(second_order_transition(ka, kb, dt))
        sca = np.array([second_order_transition_scalar(a, b, dt) for a, b in zip(ka, kb)]).T
        np.testing.assert_allclose(vec, sca, rtol=1e-13, atol=1e-15)


def test_per_joint_gains_match_independent_observers():
    """Non-uniform gains (vector transition) equal two single-gain observers run apart."""
    arm = TwoLinkPlanar()
    t = np.arange(0, 201) * DT
    rng = np.random.default_rng(3)
    q, qd, tau = (rng.standard_normal((t.size, 2)) * s for s in (0.1, 0.5, 1.0))
    both, _ = run(MomentumObserver(arm, ObserverParams(Ka=[2000.0, 8000.0],
                                                       Kb=[0.045, 0.0225])), t, q, qd, tau)
    for j, (ka, kb) in enumerate([(2000.0, 0.045), (8000.0, 0.0225)]):
        alone, _ = run(MomentumObserver(arm, ObserverParams(Ka=ka, Kb=kb)), t, q, qd, tau)
        np.testing.assert_allclose(both[:, j], alone[:, j], rtol=1e-12, atol=1e-12)
