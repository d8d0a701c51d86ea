"""Generalized-momentum external-torque observers (paper Sect. 2.2), first and second order.

Model (``dynamics.py``, paper eq. 1 written with tau_ext *on* the link)::

    M(q) q'' + C(q, q') q' + G(q) = tau + tau_ext - tau_f            tau: measured joint torque

Momentum ``p = M(q) q'`` (eq. 3) and ``M' = C + C^T`` (eq. 4) give the momentum balance
``p' = tau + C^T q' - G + tau_ext - tau_f``. With the known part
``u = tau + C^T q' - G - tau_f_hat`` (``tau_f_hat`` = optional friction model below) the
residual ``r`` estimates ``d = tau_ext - (tau_f - tau_f_hat)``; without friction compensation
this is the paper's lumped ``tau_c = tau_ext - tau_f`` (eq. 2). (The paper's eq. 1 prints
``-tau_ext``; we keep dynamics.py's sign: r > 0 pushes the link toward +q.)

Second order (eq. 5, with the feedforward factor of eqs. 6-7)::

    r'     = Ka [ -Kb r + (p - p_hat) ]                                (5)
    p_hat' = u + r,   p_hat(0) = p(0)                                 (6)-(7), O_f = p_hat

so, with ``e = p - p_hat``: ``e' = d - r`` and ``r'' + Ka Kb r' + Ka r = Ka d``, a unit-gain
second-order low-pass, ``wn = sqrt(Ka)``, ``zeta = Kb sqrt(Ka) / 2`` (per joint, Ka, Kb
diagonal). Eqs. 6-7 are garbled in the paper's text; read as printed, eq. 7 is
``r' = -Ka Kb r + Ka p - Ka [Kc tau_c + int(tau + C^T q' - G + r)]``. We choose ``Kc = 0``: the
lumped ``tau_c`` is the unknown itself and cannot be fed forward, and the remaining integral is
exactly the momentum estimate ``p_hat`` above, i.e. the "feedforward optimization factor" O_f of
eq. 6 is ``p_hat`` integrated from the momentum balance. This is what makes the observer
second order (-40 dB/decade noise roll-off, vs -20 for De Luca's), and with
``zeta >= 1`` a step in tau_ext gives no overshoot, matching the paper's claim (Fig. 5).

Defaults: the paper's ``Ka = 2000`` (wn = 44.7 rad/s) and ``Kb = 0.045`` s, i.e.
``zeta = 1.006``: just over critical, the fastest response without overshoot and with margin
against rounding; the 2 % settling time is about 5.9 / wn = 0.13 s.

First order (De Luca, "classic" in the paper, Fig. 2)::

    r = K1 [ p - int(u + r) - p(0) ]   <=>   r' = K1 (d - r)             (K1 [1/s])

Default ``K1 = 50`` 1/s (time constant 20 ms, 2 % settling 78 ms).

Discretization (any dt > 0). The caller gives samples at stamps t_k. Between samples, ``p`` is
known only through its increment, and ``int p' dt = p_{k+1} - p_k`` is exact, so the interval
mean of ``d`` is ``d_k = (p_{k+1} - p_k) / dt - mean(u)`` with ``mean(u)`` the trapezoid of the
sampled ``u`` (or the left value, ``torque_average='left'``, for a zero-order-held torque).
Holding ``d_k`` over the interval, the linear system ``x = (e, r)``,
``x' = A x + b d``, ``A = [[0, -1], [Ka, -Ka Kb]]``, has the exact solution
``x_{k+1} = x* + Phi (x_k - x*)``, ``x* = (Kb d_k, d_k)``, ``Phi = expm(A dt)`` (closed form per
joint, vectorized, cached per dt); first order: ``r_{k+1} = d_k + exp(-K1 dt) (r_k - d_k)``.

Guarantees. *Stability*: eig(Phi) = exp(lambda dt) with Re(lambda) < 0, so |eig| < 1 for every
dt > 0 and all Ka, Kb, K1 > 0 (no CFL-type limit). *Accuracy*: at the sample instants ``r`` is
the exact continuous observer's response to the interval mean of d (error 0 for a step at a
sample, to rounding, ~1e-12), up to the quadrature of ``u`` (trapezoid, dt^2/12 max|u''|).
:func:`check_gains` accepts ``wn * dt_nominal <= 1`` (Ka <= 250000 at 2 ms, 1e6 at 1 ms; the
paper's 2000 is 0.089), ``0.5 <= zeta <= 20`` and ``K1 * dt_nominal <= 1``: beyond the band
limit the estimate just follows per-sample noise and within-sample variation of tau_ext.

Friction model (optional, per joint): ``tau_f_hat = Fc tanh(q' / v_eps) + Fv q'``.
Bias (optional): ``b' = (r_raw - b) / T_b`` only on joints neither in contact nor pending; the
reported estimate is ``r = r_raw - b``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional

import numpy as np

from collab_joint_force.core.arrays import ArrayLike
from .contact import ContactDetector, ContactParams, check_contact_params
from collab_joint_force.core.dynamics import RigidBodyModel
from .discrete import (CACHE_SIZE, check_gains, format_values, K1_DT_MAX,  # noqa: F401
                       per_joint,
                       second_order_transition, second_order_transition_scalar, WN_DT_MAX,
                       ZETA_MAX, ZETA_MIN)
from .state import ObserverResult, ObserverState, STATUSES  # noqa: F401

STATUS_OK, STATUS_HELD, STATUS_RESET = 'ok', 'held', 'reset'
STATUS_REJECTED, STATUS_INIT = 'rejected', 'init'


@dataclass(frozen=True)
class ObserverParams:
    """Observer configuration; array-like fields are scalars or per-joint sequences.

    ``max_gap`` [s]: a sample interval longer than this (or a stamp going back by more) resets
    the observer from the current momentum. ``reset_mode``: 'hold' keeps r (with r' = 0),
    'zero' restarts from r = 0. ``bias_time_constant`` [s]: 0 disables the bias re-zeroing.
    ``friction_fc`` [Nm], ``friction_fv`` [Nm s/rad], ``friction_v_eps`` [rad/s]: friction model
    (both 0 = off). ``torque_average``: 'trapezoid' (sampled sensor torque) or 'left' (ZOH).
    """

    order: int = 2
    Ka: ArrayLike = 2000.0
    Kb: ArrayLike = 0.045
    K1: ArrayLike = 50.0
    dt_nominal: float = 0.002
    max_gap: float = 0.05
    reset_mode: str = 'hold'
    torque_average: str = 'trapezoid'
    friction_fc: ArrayLike = 0.0
    friction_fv: ArrayLike = 0.0
    friction_v_eps: ArrayLike = 0.01
    bias_time_constant: float = 0.0


def _param_reasons(p: ObserverParams) -> list[str]:
    reasons = check_gains(p.Ka, p.Kb, p.K1, p.order, p.dt_nominal)
    if not (math.isfinite(p.max_gap) and p.max_gap > 0.0):
        reasons.append(f'max_gap must be finite and > 0 s, got {p.max_gap}')
    if p.reset_mode not in ('hold', 'zero'):
        reasons.append(f"reset_mode must be 'hold' or 'zero', got {p.reset_mode!r}")
    if p.torque_average not in ('trapezoid', 'left'):
        reasons.append(f"torque_average must be 'trapezoid' or 'left', got {p.torque_average!r}")
    for name in ('friction_fc', 'friction_fv'):
        v = np.asarray(getattr(p, name), dtype=float)
        if not np.all(np.isfinite(v)) or np.any(v < 0.0):
            reasons.append(f'{name} must be finite and >= 0, got {format_values(v)}')
    v = np.asarray(p.friction_v_eps, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        reasons.append(f'friction_v_eps must be finite and > 0 rad/s, got {format_values(v)}')
    tb = float(p.bias_time_constant)
    if not (math.isfinite(tb) and tb >= 0.0):
        reasons.append(f'bias_time_constant must be finite and >= 0 s (0 = off), got {tb}')
    return reasons


class MomentumObserver:
    """Estimator with an explicit step, ``step(stamp, q, qd, tau) -> ObserverResult``.

    The stamps drive everything (dt = stamp - last accepted stamp); no clock is read.
    State interface (:mod:`.state`): :meth:`state` and :attr:`last` export all that one step
    hands the next, :meth:`load_state` puts it back. Read-only derived configuration:
    :attr:`kb`, :attr:`uniform_gains`, :attr:`friction_on`, :meth:`transition`. A whole
    recording is ``step`` in a loop (the offline paths run it through
    :class:`~.cycle.ObserverCycle`); there is no second, batch recursion.
    """

    def __init__(self, model: RigidBodyModel, params: ObserverParams = ObserverParams(),
                 contact: ContactParams = ContactParams()) -> None:
        reasons = _param_reasons(params)
        if reasons:
            raise ValueError('; '.join(reasons))
        self.model = model
        self.n = n = int(model.n)
        self.detector = ContactDetector(n, contact)
        self._next_model: Optional[RigidBodyModel] = None
        self._load(params)
        self.reset()

    def _load(self, params: ObserverParams) -> None:
        n = self.n
        self.params = params
        self._fc = per_joint(params.friction_fc, n)
        self._fv = per_joint(params.friction_fv, n)
        self._veps = per_joint(params.friction_v_eps, n)
        self._friction = bool(np.any(self._fc > 0.0) or np.any(self._fv > 0.0))
        self._left = params.torque_average == 'left'
        self._set_gain_arrays(params)

    def reconfigure(self, params: ObserverParams,
                    contact: Optional[ContactParams] = None) -> None:
        """Swap in a whole new configuration bumplessly (r and r' continue, as in set_gains).

        The friction model and bias settings apply from the next sample; the contact detector
        keeps its flags. Raises ValueError with every reason and changes nothing when rejected.
        """
        reasons = _param_reasons(params)
        if contact is not None:
            reasons += check_contact_params(contact)
        if reasons:
            raise ValueError('; '.join(reasons))
        rdot = self._rdot()
        self._load(params)
        if contact is not None:
            self.detector.set_params(contact)
        self._e = self._kb * self._r + rdot / self._ka

    def set_model(self, model: RigidBodyModel) -> None:
        """Swap the rigid-body model (a new load) bumplessly at the next sample.

        That sample's interval still uses the old model for both ends of ``p`` and ``u`` (so
        ``d`` holds no spurious momentum jump), the new model from then on; r and r' continue.
        """
        if int(model.n) != self.n:
            raise ValueError(f'model has {model.n} joints, the observer {self.n}')
        self._next_model = model

    # ------------------------------------------------------------------ configuration
    def _set_gain_arrays(self, p: ObserverParams) -> None:
        self._order = int(p.order)
        self._ka, self._kb, self._k1 = (per_joint(p.Ka, self.n), per_joint(p.Kb, self.n),
                                        per_joint(p.K1, self.n))
        gains = self._ka, self._kb, self._k1
        self._uniform = all(bool(np.all(g == g[0])) for g in gains)  # scalar transition
        self._cache: dict = {}

    def set_gains(self, Ka: Optional[ArrayLike] = None, Kb: Optional[ArrayLike] = None,
                  K1: Optional[ArrayLike] = None, order: Optional[int] = None) -> None:
        """Change gains (and/or order) bumplessly: r and r' continue across the change.

        Second order: ``e`` is re-derived so ``r' = Ka (e - Kb r)`` keeps its value. First
        order keeps ``r``; its ``r' = K1 (d - r)`` necessarily scales with K1. Raises
        ValueError (with :func:`check_gains` reasons) and changes nothing when rejected.
        """
        p = self.params
        new = replace(p, Ka=p.Ka if Ka is None else Ka, Kb=p.Kb if Kb is None else Kb,
                      K1=p.K1 if K1 is None else K1, order=p.order if order is None else order)
        reasons = check_gains(new.Ka, new.Kb, new.K1, new.order, new.dt_nominal)
        if reasons:
            raise ValueError('; '.join(reasons))
        rdot = self._rdot()
        self.params = new
        self._set_gain_arrays(new)
        self._e = self._kb * self._r + rdot / self._ka

    def _rdot(self) -> np.ndarray:
        if self._order == 2:
            return self._ka * (self._e - self._kb * self._r)
        return self._k1 * (self._d - self._r)

    def reset(self) -> None:
        """Forget everything; the next accepted sample initialises (status 'init')."""
        n = self.n
        self._stamp: Optional[float] = None
        self._e = np.zeros(n)
        self._r = np.zeros(n)
        self._d = np.zeros(n)
        self._bias = np.zeros(n)
        self._p = np.zeros(n)
        self._u = np.zeros(n)
        self.detector.reset()
        self._last = ObserverResult(math.nan, np.zeros(n), np.zeros(n, dtype=bool),
                                    np.full(n, np.nan), STATUS_INIT, 0.0, 'no sample yet')

    # ------------------------------------------------------------------ read-out
    @property
    def r(self) -> np.ndarray:
        """Current estimate (bias removed), (n,) [Nm]."""
        return self._r - self._bias

    @property
    def p_hat(self) -> np.ndarray:
        """Momentum estimate of eq. 6 at the last accepted sample, ``p - e``."""
        return self._p - self._e

    @property
    def last(self) -> ObserverResult:
        """The last result returned by :meth:`step`."""
        return self._last

    def state(self) -> ObserverState:
        """Copy of the internal state (the contact detector's included)."""
        contact, first_above, first_below = self.detector.events()
        return ObserverState(self._stamp, self._e.copy(), self._r.copy(), self._bias.copy(),
                             self._p.copy(), self._u.copy(), self._d.copy(), contact,
                             first_above, first_below)

    def load_state(self, state: ObserverState, last: ObserverResult) -> None:
        """Continue from ``state`` with ``last`` as the last result (see :meth:`state`).

        The configuration (gains, friction, bias, contact rules) stays the observer's own.
        """
        n = self.n
        self._stamp = state.stamp
        self._e, self._r, self._d, self._bias, self._p, self._u = (
            np.array(x, dtype=float).reshape(n) for x in (
                state.e, state.r_raw, state.d_last, state.bias, state.p_prev, state.u_prev))
        self.detector.load_events(state.contact, state.first_above, state.first_below)
        self._last = last

    @property
    def kb(self) -> np.ndarray:
        """Kb per joint (n,) [s]."""
        return self._kb

    @property
    def uniform_gains(self) -> bool:
        """True when every joint has the same gains (:meth:`transition` gives scalars)."""
        return self._uniform

    @property
    def friction_on(self) -> bool:
        """True when the friction model is on (``Fc`` or ``Fv`` above zero somewhere)."""
        return self._friction

    def friction(self, qd: np.ndarray) -> np.ndarray:
        """Friction model ``Fc tanh(q'/v_eps) + Fv q'`` (n,) [Nm]."""
        return self._fc * np.tanh(qd / self._veps) + self._fv * qd

    # ------------------------------------------------------------------ stepping
    def transition(self, dt: float) -> tuple:
        """The exact transition over ``dt``: ``(p11, p12, p21, p22)`` of ``Phi = expm(A dt)``
        (second order) or ``(exp(-K1 dt),)`` (first order); floats when the gains are
        uniform, (n,) arrays otherwise. Cached per dt."""
        phi = self._cache.get(dt)
        if phi is None:
            if self._order == 1:
                phi = (math.exp(-self._k1[0] * dt) if self._uniform
                       else np.exp(-self._k1 * dt),)
            elif self._uniform:
                phi = second_order_transition_scalar(float(self._ka[0]), float(self._kb[0]), dt)
            else:
                phi = second_order_transition(self._ka, self._kb, dt)
            if len(self._cache) >= CACHE_SIZE:
                del self._cache[next(iter(self._cache))]
            self._cache[dt] = phi
        return phi

    def _emit(self, stamp: float, status: str, dt: float, note: str = '') -> ObserverResult:
        last = self._last
        self._last = ObserverResult(stamp, last.r.copy(), last.contact.copy(),
                                    last.onset.copy(), status, dt, note)
        return self._last

    def _restart(self, p: np.ndarray, u: np.ndarray) -> None:
        """Re-initialise from the current momentum: p_hat = p - e with r' = 0."""
        if self.params.reset_mode == 'zero':
            self._r = np.zeros(self.n)
        self._d = self._r.copy()
        self._e = self._kb * self._r if self._order == 2 else np.zeros(self.n)
        self._p, self._u = p, u

    def _swap_model(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        m, self._next_model = self._next_model, None
        p = m.inertia(q) @ qd
        u = tau + m.coriolis(q, qd).T @ qd - m.gravity(q)
        if self._friction:
            u = u - self.friction(qd)
        if np.isfinite(np.concatenate((p, u))).all():
            self.model, self._p, self._u = m, p, u

    def step(self, stamp: float, q: ArrayLike, qd: ArrayLike,
             tau: ArrayLike) -> ObserverResult:
        """Advance to ``stamp`` [s] with link angle q, velocity qd and joint torque tau (n,).

        'held': dt <= 0 (repeated / reordered stamp), nothing changes. 'rejected': non-finite
        input or model output, nothing changes. 'reset': dt > max_gap or the stamp went back by
        more than max_gap; the state restarts from the current momentum (see ``reset_mode``).
        """
        n = self.n
        q = np.asarray(q, dtype=float).reshape(n)
        qd = np.asarray(qd, dtype=float).reshape(n)
        tau = np.asarray(tau, dtype=float).reshape(n)
        stamp = float(stamp)
        if not (math.isfinite(stamp) and np.isfinite(np.concatenate((q, qd, tau))).all()):
            return self._emit(self._last.stamp, STATUS_REJECTED, 0.0, 'non-finite input')
        dt = 0.0 if self._stamp is None else stamp - self._stamp
        gap = self.params.max_gap
        if self._stamp is not None and -gap <= dt <= 0.0:
            return self._emit(self._last.stamp, STATUS_HELD, dt, 'non-increasing stamp')
        m = self.model
        p = m.inertia(q) @ qd
        u = tau + m.coriolis(q, qd).T @ qd - m.gravity(q)
        if self._friction:
            u = u - self.friction(qd)
        if not np.isfinite(np.concatenate((p, u))).all():
            return self._emit(self._last.stamp, STATUS_REJECTED, 0.0, 'non-finite model output')
        if self._stamp is None:
            status, note = STATUS_INIT, ''
            self._restart(p, u)
        elif dt > gap or dt < -gap:
            status, note = STATUS_RESET, f'sample gap {dt:.6g} s outside (0, {gap:g}] s'
            self._restart(p, u)
        else:
            status, note = STATUS_OK, ''
            u_mean = self._u if self._left else 0.5 * (self._u + u)
            d = (p - self._p) / dt - u_mean
            phi = self.transition(dt)
            if self._order == 2:
                p11, p12, p21, p22 = phi
                de = self._e - self._kb * d
                dr = self._r - d
                self._e = self._kb * d + p11 * de + p12 * dr
                self._r = d + p21 * de + p22 * dr
            else:
                self._r = d + phi[0] * (self._r - d)
            self._d = d
            self._p, self._u = p, u
        if self._next_model is not None:
            self._swap_model(q, qd, tau)
        self._stamp = stamp
        r = self._r - self._bias
        contact, onset = self.detector.update(stamp, r)
        tb = self.params.bias_time_constant
        if tb > 0.0 and status == STATUS_OK:
            free = ~self.detector.busy
            alpha = -math.expm1(-dt / tb)
            self._bias = self._bias + alpha * free * (self._r - self._bias)
        self._last = ObserverResult(stamp, r, contact, onset, status, dt, note)
        return self._last
