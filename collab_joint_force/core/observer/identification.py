"""Payload and friction identification: recursive least squares on the observer's own model.

The observer (:mod:`.observer`) integrates ``p = M(q) q'`` and ``u = tau + C^T q' - G(q) -
tau_f_hat``; its residual estimates the interval mean of ``d = p' - u``, which in free motion
(``tau_ext = 0``) is zero for the *true* model and otherwise is the model error. Every model
term is affine in the parameters ``theta = (m_L, F_c, F_v)`` (load mass at the link end,
Coulomb and viscous friction of ``tau_f_hat = F_c tanh(q' / v_eps) + F_v q'``):

    M(q) = M_0(q) + m_L M_1(q),  C = C_0 + m_L C_1,  G = G_0 + m_L G_1
    d = [p_0' - u_0] + [(M_1 q')' - C_1^T q' + G_1] m_L + tanh(q' / v_eps) F_c + q' F_v

with ``M_0, C_0, G_0`` the model at zero load and ``M_1 = M(m_L = 1) - M_0`` etc. (evaluated
from the rigid-body model itself, so any model affine in its load field works:
:class:`.SingleJoint` ``mass``, :class:`.TwoLinkPlanar` ``m2``). Friction is per joint, or
one ``(F_c, F_v)`` shared by all joints (``shared_friction``).

No acceleration is differentiated: each column goes through the observer's discrete
second-order filter (the exact solution of eqs. 5-7 for the interval mean
``d_k = (p_{k+1} - p_k) / dt - (u_k + u_{k+1}) / 2``), a linear map F, so in free motion

    y := -F[p_0' - u_0] = F[regressor] theta = Phi theta        (exact up to sensor noise)

and ``y - Phi theta_hat`` is (to the filter's rounding) the observer's residual with the
parameters ``theta_hat``: the *residual before* of an identification. The filter starts from
rest at the first sample (and after a gap), which keeps the identity exact from the start.

:class:`RecursiveLeastSquares` solves ``y = Phi theta`` sample by sample: gain
``K = P Phi^T (lam I + Phi P Phi^T)^-1``, ``theta += K (y - Phi theta)``,
``P = (P - K Phi P) / lam`` (``lam = 1``: plain least squares over the window, started from a
weak prior; ``lam = exp(-dt / T)``: continuous adaptation with memory ``T``).
:class:`PayloadIdentifier` keeps the rows of the last ``window`` seconds, identifies from them
on request (after checking the motion excites the parameters), adapts continuously when asked,
and fits a held contact flag (:mod:`.model_error`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.core.dynamics import GRAVITY, RigidBodyModel, SingleJoint, TwoLinkPlanar
from .discrete import second_order_transition

#: the load field of each supported rigid-body model
LOAD_FIELDS = {SingleJoint: 'mass', TwoLinkPlanar: 'm2'}


def load_field(model: RigidBodyModel) -> str:
    """Name of the model's load-mass field; ValueError for a model without one."""
    for kind, name in LOAD_FIELDS.items():
        if isinstance(model, kind):
            return name
    raise ValueError(f'no load identification for model {type(model).__name__}')


def parameter_names(n: int, shared_friction: bool = True) -> Tuple[str, ...]:
    """Names of the identified parameters, in the order of ``theta``."""
    if shared_friction:
        return ('load_mass', 'friction_coulomb', 'friction_viscous')
    return (('load_mass',) + tuple(f'friction_coulomb[{i}]' for i in range(n))
            + tuple(f'friction_viscous[{i}]' for i in range(n)))


class Regressor:
    """The affine decomposition of ``p`` and ``u`` (module docstring) for one model."""

    def __init__(self, model: RigidBodyModel, v_eps: float = 0.01,
                 shared_friction: bool = True) -> None:
        name = load_field(model)
        self.n = n = int(model.n)
        self.m0 = replace(model, **{name: 0.0})
        self.m1 = replace(model, **{name: 1.0})
        self.v_eps = float(v_eps)
        self.shared = bool(shared_friction)
        self.k = 3 if self.shared else 1 + 2 * n
        self.names = parameter_names(n, self.shared)
        # the single joint's terms as plain floats (the node calls this on every sample)
        self._single = None
        if isinstance(model, SingleJoint):
            g = GRAVITY if model.gravity_on else 0.0
            self._single = (model.inertia_extra, model.length ** 2, g * model.length)

    def columns(self, q: np.ndarray, qd: np.ndarray,
                tau: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``(P, U)``, each (n, 1 + k): column 0 the parameter-free part, then one per
        parameter, with ``p = P [1, theta]`` and ``u = U [1, theta]``."""
        if self._single is not None:
            inertia, l2, gl = self._single
            v, v_eps = float(qd[0]), self.v_eps
            return (np.array([[inertia * v, l2 * v, 0.0, 0.0]]),
                    np.array([[float(tau[0]), -gl * math.cos(float(q[0])),
                               -math.tanh(v / v_eps), -v]]))
        n, k = self.n, self.k
        m0, m1 = self.m0, self.m1
        M0 = m0.inertia(q)
        C0 = m0.coriolis(q, qd)
        G0 = m0.gravity(q)
        P = np.zeros((n, 1 + k))
        U = np.zeros((n, 1 + k))
        P[:, 0] = M0 @ qd
        P[:, 1] = (m1.inertia(q) - M0) @ qd
        U[:, 0] = tau + C0.T @ qd - G0
        U[:, 1] = (m1.coriolis(q, qd) - C0).T @ qd - (m1.gravity(q) - G0)
        sgn = np.tanh(qd / self.v_eps)
        if self.shared:
            U[:, 2] = -sgn
            U[:, 3] = -qd
        else:
            idx = np.arange(n)
            U[idx, 2 + idx] = -sgn
            U[idx, 2 + n + idx] = -qd
        return P, U


class RegressorFilter:
    """The observer's second-order filter applied to every column of the regressor."""

    def __init__(self, regressor: Regressor, Ka: Sequence[float], Kb: Sequence[float],
                 max_gap: float = 0.05) -> None:
        self.reg = regressor
        n = regressor.n
        self.ka = np.broadcast_to(np.asarray(Ka, dtype=float), (n,)).copy()[:, None]
        self.kb = np.broadcast_to(np.asarray(Kb, dtype=float), (n,)).copy()[:, None]
        self.max_gap = float(max_gap)
        self._cache: dict = {}
        self.reset()

    def reset(self) -> None:
        """Forget the state; the next sample restarts the filter from rest."""
        self._stamp: Optional[float] = None
        self._P = self._U = None
        shape = (self.reg.n, 1 + self.reg.k)
        self._E = np.zeros(shape)
        self._R = np.zeros(shape)

    def _phi(self, dt: float) -> Tuple[np.ndarray, ...]:
        phi = self._cache.get(dt)
        if phi is None:
            phi = tuple(x[:, None] for x in second_order_transition(self.ka[:, 0],
                                                                    self.kb[:, 0], dt))
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[dt] = phi
        return phi

    def step(self, stamp: float, q: np.ndarray, qd: np.ndarray,
             tau: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """Advance to ``stamp``; return ``(Phi (n, k), y (n,))``, or None on the first sample,
        after a gap (restart) or for a non-increasing stamp."""
        P, U = self.reg.columns(q, qd, tau)
        if not (np.isfinite(P).all() and np.isfinite(U).all()):
            return None
        dt = math.inf if self._stamp is None else stamp - self._stamp
        if 0.0 >= dt >= -self.max_gap:
            return None
        if not 0.0 < dt <= self.max_gap:
            self.reset()
            self._stamp, self._P, self._U = stamp, P, U
            return None
        D = (P - self._P) / dt - 0.5 * (U + self._U)
        p11, p12, p21, p22 = self._phi(dt)
        de = self._E - self.kb * D
        dr = self._R - D
        self._E = self.kb * D + p11 * de + p12 * dr
        self._R = D + p21 * de + p22 * dr
        self._stamp, self._P, self._U = stamp, P, U
        return self._R[:, 1:].copy(), -self._R[:, 0]


class RecursiveLeastSquares:
    """Vector-output RLS with exponential forgetting (module docstring).

    ``cov_max``: the covariance is not inflated by the forgetting beyond this trace (no
    wind-up while the motion does not excite some parameter).
    """

    def __init__(self, theta0: Sequence[float], cov0: np.ndarray,
                 forgetting: float = 1.0) -> None:
        self.theta = np.asarray(theta0, dtype=float).copy()
        cov0 = np.asarray(cov0, dtype=float)
        self.P = np.diag(cov0) if cov0.ndim == 1 else cov0.copy()
        self.cov_max = float(np.trace(self.P))
        self.forgetting = float(forgetting)
        self.updates = 0

    def update(self, phi: np.ndarray, y: np.ndarray, forgetting: Optional[float] = None
               ) -> None:
        """One sample: regressor rows ``phi`` (m, k), outputs ``y`` (m,)."""
        lam = self.forgetting if forgetting is None else float(forgetting)
        P = self.P
        PhT = P @ phi.T
        if phi.shape[0] == 1:        # one joint: a scalar innovation variance
            K = PhT / (lam + float(phi[0] @ PhT[:, 0]))
        else:
            K = np.linalg.solve(lam * np.eye(phi.shape[0]) + phi @ PhT, PhT.T).T
        self.theta = self.theta + K @ (y - phi @ self.theta)
        P = P - K @ PhT.T
        if lam < 1.0 and np.trace(P) / lam <= self.cov_max:
            P = P / lam
        self.P = 0.5 * (P + P.T)
        self.updates += 1


@dataclass(frozen=True)
class IdentifyParams:
    """Identification settings.

    ``window`` [s]: rows kept for ``identify``. An identification needs ``min_time`` [s] of
    rows with every joint moving over ``min_range`` [rad] and at ``min_speed`` [rad/s] in both
    directions (Coulomb friction only shows at velocity reversals), and a normalized regressor
    condition number below ``max_condition``. ``prior_rel``: the prior's standard deviation
    relative to the current values (floors ``prior_floor``: 0.1 kg, 0.01 Nm, 0.01 Nm s/rad).
    ``time_constant`` [s]: the continuous mode's memory.
    """

    window: float = 5.0
    min_time: float = 2.0
    min_range: float = 0.2
    min_speed: float = 0.05
    max_condition: float = 1.0e3
    prior_rel: float = 10.0
    continuous_prior_rel: float = 0.5
    prior_floor: Tuple[float, float, float] = (0.1, 0.01, 0.01)
    time_constant: float = 20.0


def check_identify_params(p: IdentifyParams) -> List[str]:
    """Reasons why ``p`` is unusable (empty when fine)."""
    out = []
    for name in ('window', 'min_time', 'min_range', 'min_speed', 'max_condition', 'prior_rel',
                 'continuous_prior_rel', 'time_constant'):
        v = float(getattr(p, name))
        if not (math.isfinite(v) and v > 0.0):
            out.append(f'identify {name} must be finite and > 0, got {v}')
    if not out and p.min_time > p.window:
        out.append(f'identify min_time {p.min_time:g} s must not exceed the window '
                   f'{p.window:g} s')
    return out


@dataclass(frozen=True)
class Identification:
    """An identification and its confidence; ``ok`` False: ``reason`` says why not applied.

    Residuals [Nm] are of the filtered model equation over the window, i.e. the observer's
    free-motion residual with the parameters before and with the result; ``condition`` is
    that of the column-normalized regressor; ``std`` the parameters' standard deviations
    from the fit's residual variance.
    """

    ok: bool
    reason: str
    names: Tuple[str, ...]
    theta: np.ndarray
    theta_before: np.ndarray
    std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rms_before: float = math.nan
    rms_after: float = math.nan
    peak_before: float = math.nan
    peak_after: float = math.nan
    condition: float = math.nan
    samples: int = 0
    span_s: float = 0.0
    q_range: Tuple[float, ...] = ()

    def summary(self) -> str:
        """One line: the values, the residual before -> after, the condition."""
        vals = ', '.join(f'{n} {b:.4g} -> {a:.4g}' for n, b, a in
                         zip(self.names, self.theta_before, self.theta))
        text = (f'{vals}; residual rms {self.rms_before:.3g} -> {self.rms_after:.3g} Nm, '
                f'peak {self.peak_before:.3g} -> {self.peak_after:.3g} Nm; condition '
                f'{self.condition:.3g}; {self.samples} samples over {self.span_s:.2f} s')
        if self.ok:
            return text
        return self.reason if math.isnan(self.rms_before) else f'{self.reason} ({text})'


Row = Tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]


def stack(rows: Sequence[Row]) -> Tuple[np.ndarray, ...]:
    """Arrays of rows: t (N,), Phi (N, n, k), y (N, n), q (N, n), qd (N, n), flag (N,)."""
    t = np.array([r[0] for r in rows])
    return (t, np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
            np.array([r[3] for r in rows]), np.array([r[4] for r in rows]),
            np.array([r[5] for r in rows], dtype=bool))


def condition(phi: np.ndarray) -> float:
    """Condition number of the regressor (N, n, k) with its columns scaled to unit norm."""
    a = phi.reshape(-1, phi.shape[-1])
    norms = np.linalg.norm(a, axis=0)
    if not len(a) or np.any(norms <= 0.0):
        return math.inf
    s = np.linalg.svd(a / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf


def excitation_reasons(t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                       p: IdentifyParams) -> List[str]:
    """Why the window's motion cannot identify (empty when it can)."""
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    rng = np.ptp(q, axis=0) if len(t) else np.zeros(q.shape[-1:])
    both = (np.max(qd, axis=0) >= p.min_speed) & (np.min(qd, axis=0) <= -p.min_speed) \
        if len(t) else np.zeros(q.shape[-1:], dtype=bool)
    if span + 1e-9 >= p.min_time and np.all(rng >= p.min_range) and np.all(both):
        return []
    return [f'needs {p.min_time:g} s of free motion over {p.min_range:g} rad per joint at '
            f'{p.min_speed:g} rad/s in both directions (the last {p.window:g} s); has '
            f'{span:.2f} s without a contact flag over {np.array2string(rng, precision=3)} rad'
            + ('' if np.all(both) else ', not both directions')]


def prior_cov(theta: np.ndarray, names: Sequence[str], rel: float,
              floor: Sequence[float]) -> np.ndarray:
    """Diagonal prior covariance: ``(rel max(|theta_i|, floor_i))^2``."""
    fl = np.array([floor[0] if n == 'load_mass' else
                   (floor[1] if n.startswith('friction_coulomb') else floor[2])
                   for n in names])
    return (rel * np.maximum(np.abs(theta), fl)) ** 2


def fit(phi: np.ndarray, y: np.ndarray, theta_before: np.ndarray, names: Tuple[str, ...],
        p: IdentifyParams, t: Optional[np.ndarray] = None) -> Identification:
    """Run RLS (no forgetting, weak prior at ``theta_before``) over rows Phi (N, n, k),
    y (N, n) and score the result."""
    rls = RecursiveLeastSquares(theta_before, prior_cov(theta_before, names, p.prior_rel,
                                                        p.prior_floor))
    for ph, yy in zip(phi, y):
        rls.update(ph, yy)
    e0 = y - phi @ theta_before
    e1 = y - phi @ rls.theta
    dof = max(e1.size - len(names), 1)
    sigma2 = float(np.sum(e1 ** 2)) / dof
    span = float(t[-1] - t[0]) if t is not None and len(t) > 1 else 0.0
    return Identification(
        True, '', names, rls.theta.copy(), np.asarray(theta_before, dtype=float).copy(),
        np.sqrt(np.maximum(np.diag(rls.P), 0.0) * sigma2),
        float(np.sqrt(np.mean(e0 ** 2))), float(np.sqrt(np.mean(e1 ** 2))),
        float(np.max(np.abs(e0))), float(np.max(np.abs(e1))), condition(phi), len(y), span)
