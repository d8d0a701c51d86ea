"""Batch stepping of :class:`~.observer.MomentumObserver` over a whole recording.

``run_batch(obs, stamps, q, qd, tau)`` gives, sample for sample, what ``obs.step`` would give
for the same inputs in the same order (statuses 'init' / 'ok' / 'held' / 'reset' / 'rejected',
estimate, contact flags, onsets), and the state ``step`` would leave the observer in, bit for
bit: the same IEEE operations in the same order, on Python floats instead of (n,)
arrays. ``step`` costs about 25 us a sample in numpy dispatch (one joint, measured here), this
about 0.7 us per joint (and much less for the statuses of a regular run, decided with numpy).

Why it can loop per joint: with diagonal gains every equation of the observer is per joint
(see :mod:`.observer`)::

    d_k   = (p_k - p_{k-1}) / dt - mean(u)                      (interval mean of the unknown)
    e, r <- x* + Phi (x - x*),  x* = (Kb d_k, d_k)              (second order, exact ZOH)
    r    <- d_k + exp(-K1 dt) (r - d_k)                         (first order)
    b    <- b + (1 - e^{-dt / T_b}) (r - b)   on joints neither in contact nor pending

and so are the contact detector's threshold / hysteresis / duration rules (:mod:`.contact`).
Only the *status* of a sample (non-finite input or model output, repeated stamp, gap) is
shared by all joints, so it is decided first, for all samples (pass 1), then each joint runs
its scalar recursion over the samples (pass 2).

The model terms ``p = M(q) q'`` and ``u = tau + C^T q' - G - tau_f_hat`` are evaluated for all
samples at once for :class:`~.dynamics.SingleJoint` (``M`` constant, ``C = 0``: exactly the
operations of ``step``, ``0 + M q'`` and ``(tau + 0) - G`` as its 1 x 1 matmul gives them) and
sample by sample through the model's own methods otherwise.

It goes through the observer's state interface (:mod:`.observer_state`) only: it starts from
``obs.state()`` and ``obs.last``, reads the configuration from ``obs.params``, ``obs.model`` and
the read-only derived values (``kb``, ``uniform_gains``, ``friction_on``, ``transition``,
``detector.limits``), and returns the final state; ``MomentumObserver.run`` loads it.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, NamedTuple, Tuple

import numpy as np

from collab_joint_force.core.dynamics import SingleJoint
from .state import HELD, INIT, OK, ObserverResult, ObserverState, REJECTED, RESET, STATUSES

_NAN = math.nan


class BatchResult(NamedTuple):
    """Per-sample results of :func:`run_batch` (``N`` samples, ``n`` joints).

    ``stamp`` (N,) as ``ObserverResult.stamp`` (the last accepted stamp for held / rejected
    samples), ``r`` (N, n) estimate, ``contact`` (N, n) bool, ``onset`` (N, n), ``status``
    (N,) codes into :data:`STATUSES`, ``dt`` (N,) as ``ObserverResult.dt``.
    """

    stamp: np.ndarray
    r: np.ndarray
    contact: np.ndarray
    onset: np.ndarray
    status: np.ndarray
    dt: np.ndarray


def _momentum(obs: Any, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
              finite: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``p`` and ``u`` (N, n) as ``step`` computes them; NaN where the inputs are not finite."""
    m = obs.model
    N, n = q.shape
    with np.errstate(all='ignore'):
        if type(m) is SingleJoint:
            mass = m.inertia(q[0])[0, 0]
            p = mass * qd + 0.0
            g = m.gravity(np.ascontiguousarray(q[:, 0])).reshape(N, 1)
            u = (tau + 0.0) - g
        else:
            p = np.full((N, n), _NAN)
            u = np.full((N, n), _NAN)
            for k in np.flatnonzero(finite):
                qk, qdk = q[k], qd[k]
                p[k] = m.inertia(qk) @ qdk
                u[k] = tau[k] + m.coriolis(qk, qdk).T @ qdk - m.gravity(qk)
        if obs.friction_on:
            u = u - obs.friction(qd)
    return p, u


def _statuses(obs: Any, start: ObserverState, t: np.ndarray, finite_in: np.ndarray,
              finite_model: np.ndarray) -> Tuple[List[int], List[float], List[float], Any]:
    """Pass 1: status, dt and reported stamp of every sample; the last accepted stamp.

    A run of finite samples with 0 < dt <= max_gap (the normal case) is all 'ok' and is
    decided with numpy; anything else goes sample by sample.
    """
    gap = obs.params.max_gap
    prev = start.stamp
    if finite_in.all() and finite_model.all():
        first = t[0] if prev is None else prev
        dt = np.diff(t, prepend=first)
        if ((dt > 0.0) & (dt <= gap))[0 if prev is not None else 1:].all():
            codes = [OK] * len(t)
            if prev is None:
                codes[0] = INIT
            stamps = t.tolist()
            return codes, dt.tolist(), stamps, stamps[-1]
    shown = obs.last.stamp
    fin, fmod = finite_in.tolist(), finite_model.tolist()
    codes, dts, stamps = [], [], []
    for k, s in enumerate(t.tolist()):
        dt = 0.0
        if not fin[k]:
            code = REJECTED
        elif prev is None:
            code = INIT if fmod[k] else REJECTED
        else:
            dt = s - prev
            if -gap <= dt <= 0.0:
                code = HELD
            elif not fmod[k]:
                code, dt = REJECTED, 0.0
            elif dt > gap or dt < -gap:
                code = RESET
            else:
                code = OK
        if code < HELD:
            prev = shown = s
        codes.append(code)
        dts.append(dt)
        stamps.append(shown)
    return codes, dts, stamps, prev


def _joint(obs: Any, start: ObserverState, j: int, codes: List[int], dts: List[float],
           t: List[float], p: List[float], u: List[float], phis: Dict[float, Any],
           alphas: List[float]) -> Tuple[List[float], List[bool], List[float], Tuple[float, ...]]:
    """Pass 2 for joint ``j``: the estimate, flag and onset of every sample; final state."""
    lim = obs.detector.limits
    order2 = int(obs.params.order) == 2
    left = obs.params.torque_average == 'left'
    zero = obs.params.reset_mode == 'zero'
    kb = float(obs.kb[j])
    thr, rel = float(lim.threshold[j]), float(lim.release[j])
    min_dur, rel_dur = lim.min_duration, lim.release_duration
    e, r, d, b = (float(start.e[j]), float(start.r_raw[j]), float(start.d_last[j]),
                  float(start.bias[j]))
    pp, up = float(start.p_prev[j]), float(start.u_prev[j])
    c = bool(start.contact[j])
    fa, fb = float(start.first_above[j]), float(start.first_below[j])
    last = obs.last
    cr, cc, co = float(last.r[j]), bool(last.contact[j]), float(last.onset[j])
    out_r, out_c, out_o = [], [], []
    put_r, put_c, put_o = out_r.append, out_c.append, out_o.append
    isfinite = math.isfinite
    nan = _NAN
    for k, code in enumerate(codes):
        if code == OK:
            pk, uk = p[k], u[k]
            dt = dts[k]
            dk = (pk - pp) / dt - (up if left else 0.5 * (up + uk))
            if order2:
                p11, p12, p21, p22 = phis[dt]
                de = e - kb * dk
                dr = r - dk
                e = kb * dk + p11 * de + p12 * dr
                r = dk + p21 * de + p22 * dr
            else:
                r = dk + phis[dt][0] * (r - dk)
            d = dk
        elif code < HELD:                       # init / reset: restart from the momentum
            pk, uk = p[k], u[k]
            if zero:
                r = 0.0
            d = r
            e = kb * r if order2 else 0.0
        else:                                   # held / rejected: the last result again
            put_r(cr)
            put_c(cc)
            put_o(co)
            continue
        pp, up = pk, uk
        cr = rr = r - b
        a = abs(rr)
        if c or fa == fa or a > thr:
            # contact detector (contact.ContactDetector.update, one joint); an idle joint
            # below the threshold changes nothing
            s = t[k]
            valid = isfinite(a)
            confirm = release = False
            if a > thr:
                if not c:
                    if fa != fa:
                        fa = s
                    confirm = s - fa >= min_dur
            elif valid and not c:
                fa = nan
            if valid and c:
                if a < rel:
                    if fb != fb:
                        fb = s
                    release = s - fb >= rel_dur
                else:
                    fb = nan
            c = (c or confirm) and not release
            if release:
                fa = fb = nan
        if alphas and code == OK and not (c or fa == fa):
            b = b + alphas[k] * (r - b)
        cc, co = c, fa if c else nan
        put_r(cr)
        put_c(cc)
        put_o(co)
    return out_r, out_c, out_o, (e, r, d, b, pp, up, c, fa, fb)


def run_batch(obs: Any, stamps: Any, q: Any, qd: Any, tau: Any
              ) -> Tuple[BatchResult, ObserverState, ObserverResult]:
    """N samples (``stamps`` (N,), ``q``, ``qd``, ``tau`` (N, n)) from ``obs``'s state ->
    ``(results, final state, last result)``; ``obs`` itself is not changed."""
    n = obs.n
    start = obs.state()
    t_arr = np.asarray(stamps, dtype=float).reshape(-1)
    N = t_arr.shape[0]
    q = np.asarray(q, dtype=float).reshape(N, n)
    qd = np.asarray(qd, dtype=float).reshape(N, n)
    tau = np.asarray(tau, dtype=float).reshape(N, n)
    if N == 0:
        z = np.zeros((0, n))
        return (BatchResult(np.zeros(0), z, z.astype(bool), z.copy(),
                            np.zeros(0, dtype=np.uint8), np.zeros(0)), start, obs.last)
    finite_in = (np.isfinite(t_arr) & np.isfinite(q).all(1) & np.isfinite(qd).all(1)
                 & np.isfinite(tau).all(1))
    p, u = _momentum(obs, q, qd, tau, finite_in)
    finite_model = np.isfinite(p).all(1) & np.isfinite(u).all(1)
    codes, dts, shown, last_stamp = _statuses(obs, start, t_arr, finite_in, finite_model)
    t = t_arr.tolist()
    ok_dts = np.asarray(dts)[np.asarray(codes) == OK]
    phi_of = {dt: obs.transition(dt) for dt in np.unique(ok_dts).tolist()}
    tb = obs.params.bias_time_constant
    alphas = ([-math.expm1(-dt / tb) if code == OK else 0.0 for code, dt in zip(codes, dts)]
              if tb > 0.0 else [])
    cols, finals = [], []
    for j in range(n):
        ph = phi_of if obs.uniform_gains else {
            dt: tuple(float(v[j]) for v in x) for dt, x in phi_of.items()}
        col = _joint(obs, start, j, codes, dts, t, p[:, j].tolist(), u[:, j].tolist(), ph,
                     alphas)
        cols.append(col[:3])
        finals.append(col[3])
    r = np.array([c[0] for c in cols]).T
    contact = np.array([c[1] for c in cols], dtype=bool).T
    onset = np.array([c[2] for c in cols]).T
    status = np.array(codes, dtype=np.uint8)
    state, last = _final(obs, finals, last_stamp, codes, dts, shown, bool(finite_in[-1]), r,
                         contact, onset)
    return BatchResult(np.array(shown), r, contact, onset, status, np.array(dts)), state, last


def _final(obs: Any, finals: List[tuple], last_stamp: Any, codes: List[int],
           dts: List[float], shown: List[float], input_ok: bool, r: np.ndarray,
           contact: np.ndarray, onset: np.ndarray) -> Tuple[ObserverState, ObserverResult]:
    """The state and last result the same ``step`` calls would leave ``obs`` with."""
    e, rr, d, b, pp, up, c, fa, fb = (np.array(v, dtype=float) for v in zip(*finals))
    state = ObserverState(last_stamp, e, rr, b, pp, up, d, c.astype(bool), fa, fb)
    code, dt = codes[-1], dts[-1]
    notes = {REJECTED: 'non-finite input' if not input_ok else 'non-finite model output',
             HELD: 'non-increasing stamp',
             RESET: f'sample gap {dt:.6g} s outside (0, {obs.params.max_gap:g}] s'}
    last = ObserverResult(shown[-1], r[-1].copy(), contact[-1].copy(), onset[-1].copy(),
                          STATUSES[code], dt, notes.get(code, ''))
    return state, last
