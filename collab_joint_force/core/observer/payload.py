"""Online payload and friction identification beside the observer, and the model-error check.

:class:`PayloadIdentifier` is fed the observer's samples and its contact flag
(``step(stamp, q, qd, tau, flagged)``); it filters the regressor of :mod:`.identification`,
keeps the rows of the last ``window`` seconds and offers:

* :meth:`~PayloadIdentifier.identify`: RLS over the window's usable rows (no flag, or a flag
  judged a model error), refused with the reason when the motion does not excite the
  parameters or the fit leaves a residual above ``max_rms`` (a contact in the window);
* continuous adaptation (``continuous = True``): an RLS with memory ``time_constant`` updated
  on every usable row; :meth:`~PayloadIdentifier.proposal` returns its estimate once it differs
  from the applied values;
* the *model-error check* of a held contact flag: once the flag has been held ``hold_s`` and the
  joints moved over ``min_range``, the estimate since the onset ``z = y - Phi theta_hat`` is
  fitted by the regressor, ``z ~ Phi dtheta``; a fit explaining ``R^2 = 1 - |z - Phi
  dtheta|^2 / |z|^2 >= min_fit`` of it says the "contact" follows q and q' as a model error
  does (a real contact does not follow the rigid-body regressor of a moving joint), *and*
  the fit beats a constant push by ``max_offset_ratio``: the same fit with the load column
  replaced by a constant per joint must leave at least ``1 / max_offset_ratio`` times the
  residual energy (over a small range of q, ``G ~ cos q`` hardly differs from a constant, and a
  steady push must not be taken for a heavier load). The episode's rows then count as free
  motion for ``identify`` and the continuous mode.

Limits: a contact that itself follows cos q and q' (a spring centred on the trajectory, a
hand moving with the joint) fits too. ``identify`` itself trusts the user that the window was
free motion (a steady push during it would be absorbed into the load); its fit check refuses
only what the model cannot explain.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
import math
from typing import Deque, Optional, Sequence, Set, Tuple

import numpy as np

from collab_joint_force.core.dynamics import RigidBodyModel
from .identification import (excitation_reasons, fit, Identification, IdentifyParams, prior_cov,
                             RecursiveLeastSquares, Regressor, RegressorFilter, Row, stack)


@dataclass(frozen=True)
class ModelErrorParams:
    """``hold_s`` [s] a flag must be held before it is fitted, every ``every_s`` [s];
    ``min_fit``: the R^2 above which it is called a model error; ``min_range`` [rad] of
    motion since the onset on every joint."""

    hold_s: float = 1.0
    every_s: float = 0.25
    min_fit: float = 0.9
    min_range: float = 0.2
    max_offset_ratio: float = 0.5


@dataclass(frozen=True)
class ModelErrorFit:
    """The fit of a held flag (module docstring): ``model_error`` when it explains it."""

    model_error: bool
    onset: float
    stamp: float
    r2: float
    r2_offset: float
    rms: float
    rms_after: float
    theta_fit: np.ndarray
    q_range: Tuple[float, ...]

    def summary(self, names: Sequence[str]) -> str:
        vals = ', '.join(f'{n} ~ {v:.4g}' for n, v in zip(names, self.theta_fit))
        return (f'flag held {self.stamp - self.onset:.2f} s; the regressor of q and dq/dt '
                f'explains R2 = {self.r2:.3f} of the estimate (rms {self.rms:.3g} -> '
                f'{self.rms_after:.3g} Nm) with {vals}; a constant push explains '
                f'R2 = {self.r2_offset:.3f}')


class PayloadIdentifier:
    """Rows, identification, continuous adaptation and the model-error check (module doc).

    ``theta``: the values the observer uses now (``names`` order); ``Ka``, ``Kb``: the
    observer's gains (its filter); ``v_eps`` its friction smoothing.
    """

    def __init__(self, model: RigidBodyModel, theta: Sequence[float], Ka: Sequence[float],
                 Kb: Sequence[float], v_eps: float = 0.01, max_gap: float = 0.05,
                 params: IdentifyParams = IdentifyParams(),
                 monitor: ModelErrorParams = ModelErrorParams(),
                 shared_friction: bool = True) -> None:
        self.regressor = Regressor(model, v_eps, shared_friction)
        self.names = self.regressor.names
        self.filter = RegressorFilter(self.regressor, Ka, Kb, max_gap)
        self.params = params
        self.monitor = monitor
        self.theta = np.asarray(theta, dtype=float).copy()
        if self.theta.shape != (len(self.names),):
            raise ValueError(f'theta needs {len(self.names)} values {self.names}, got '
                             f'{self.theta.shape}')
        self._rows: Deque[Row] = deque()
        self._episode = 0          # current flag episode (0: no flag)
        self._episodes = 0
        self._onset = math.nan
        self._next_check = math.inf
        self._model_errors: Set[int] = set()
        self.fit_result: Optional[ModelErrorFit] = None
        self.continuous = False
        self._rls: Optional[RecursiveLeastSquares] = None
        self._last_fed = -math.inf

    # ------------------------------------------------------------------ values
    def set_theta(self, theta: Sequence[float], restart: bool = True) -> None:
        """The values the observer now uses; ``restart``: the continuous RLS starts over
        from them (a user's or identify's change), else it keeps its memory."""
        self.theta = np.asarray(theta, dtype=float).copy()
        if restart:
            self._rls = None

    def forget(self) -> None:
        """Drop the stored rows and restart the filter (the regressor itself changed)."""
        self._rows.clear()
        self.filter.reset()
        self._rls = None

    def set_continuous(self, on: bool) -> None:
        """Switch the continuous mode; switching on starts its RLS at the current values."""
        self.continuous = bool(on)
        self._rls = None

    # ------------------------------------------------------------------ stepping
    def step(self, stamp: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             flagged: bool) -> None:
        """One observer sample and the observer's (any-joint) contact flag after it."""
        out = self.filter.step(stamp, q, qd, tau)
        if flagged and not self._episode:
            self._episodes += 1
            self._episode = self._episodes
            self._onset = stamp
            self._next_check = stamp + self.monitor.hold_s
        elif not flagged and self._episode:
            self._episode = 0
            self.fit_result = None
            self._next_check = math.inf
        if out is None:
            return
        row = (stamp, out[0], out[1], np.array(q, dtype=float), np.array(qd, dtype=float),
               self._episode)
        rows = self._rows
        rows.append(row)
        while rows and rows[0][0] < stamp - self.params.window - 1e-9:
            rows.popleft()
        if self._episode and stamp >= self._next_check:
            self._next_check = stamp + self.monitor.every_s
            self._check_model_error(stamp)
        if self.continuous and self._usable(row[5]):
            self._feed([row])

    def _usable(self, episode: int) -> bool:
        return episode == 0 or episode in self._model_errors

    # ------------------------------------------------------------------ model error
    def _check_model_error(self, stamp: float) -> None:
        ep = self._episode
        rows = [r for r in self._rows if r[5] == ep]
        if len(rows) < 10:
            return
        t, phi, y, q, _qd, _ = stack(rows)
        z = y - phi @ self.theta
        a = phi.reshape(-1, phi.shape[-1])
        dth, *_ = np.linalg.lstsq(a, z.reshape(-1), rcond=None)
        after = z.reshape(-1) - a @ dth
        # the competitor: a constant per joint in place of the load column
        n = phi.shape[1]
        off = np.concatenate((np.broadcast_to(np.eye(n), (len(phi), n, n)), phi[..., 1:]),
                             axis=-1).reshape(-1, n + phi.shape[-1] - 1)
        c, *_ = np.linalg.lstsq(off, z.reshape(-1), rcond=None)
        sse, sse_off = float(np.sum(after ** 2)), float(np.sum((z.reshape(-1) - off @ c) ** 2))
        ss = float(np.sum(z ** 2))
        r2 = 1.0 - sse / ss if ss > 0.0 else 0.0
        r2_off = 1.0 - sse_off / ss if ss > 0.0 else 0.0
        rng = np.ptp(q, axis=0)
        m = self.monitor
        yes = bool(r2 >= m.min_fit and sse <= m.max_offset_ratio * sse_off
                   and np.all(rng >= m.min_range))
        self.fit_result = ModelErrorFit(yes, self._onset, stamp, r2, r2_off,
                                        float(np.sqrt(np.mean(z ** 2))),
                                        float(np.sqrt(np.mean(after ** 2))),
                                        self.theta + dth, tuple(float(x) for x in rng))
        if yes and ep not in self._model_errors:
            self._model_errors.add(ep)
            if self.continuous:
                self._feed(rows)   # the episode so far now counts as free motion

    # ------------------------------------------------------------------ identification
    def window(self) -> Tuple[np.ndarray, ...]:
        """The usable rows of the window, stacked (see :func:`.identification.stack`)."""
        rows = [r for r in self._rows if self._usable(r[5])]
        if not rows:
            n, k = self.regressor.n, self.regressor.k
            return (np.zeros(0), np.zeros((0, n, k)), np.zeros((0, n)), np.zeros((0, n)),
                    np.zeros((0, n)), np.zeros(0, dtype=bool))
        return stack(rows)

    def identify(self, max_rms: float = math.inf) -> Identification:
        """Identify from the window (module docstring); ``ok`` False with the reason when the
        motion does not suffice, the regressor is ill-conditioned or the fit leaves more than
        ``max_rms`` [Nm]. Does not apply anything: call :meth:`set_theta` once applied."""
        p = self.params
        t, phi, y, q, qd, _ = self.window()
        none = Identification(False, '', self.names, self.theta.copy(), self.theta.copy(),
                              samples=len(t))
        reasons = excitation_reasons(t, q, qd, p)
        if reasons:
            return _refused(none, reasons[0])
        res = fit(phi, y, self.theta, self.names, p, t)
        res = _with_range(res, np.ptp(q, axis=0))
        if not res.condition <= p.max_condition:
            return _refused(res, f'regressor condition {res.condition:.3g} above '
                                 f'{p.max_condition:g}: the motion does not separate the '
                                 'parameters')
        if not res.rms_after <= max_rms:
            return _refused(res, f'the model leaves {res.rms_after:.3g} Nm rms unexplained '
                                 f'(limit {max_rms:.3g} Nm): a contact in the window?')
        if np.any(res.theta < 0.0):
            bad = [n for n, v in zip(self.names, res.theta) if v < 0.0]
            return _refused(res, f'negative {", ".join(bad)}: not a physical fit')
        return res

    # ------------------------------------------------------------------ continuous
    def _feed(self, rows: Sequence[Row]) -> None:
        p = self.params
        if self._rls is None:
            self._rls = RecursiveLeastSquares(self.theta, prior_cov(
                self.theta, self.names, p.continuous_prior_rel, p.prior_floor))
        rls = self._rls
        for r in rows:
            if r[0] <= self._last_fed:
                continue
            dt = r[0] - self._last_fed if math.isfinite(self._last_fed) else 0.0
            rls.update(r[1], r[2], math.exp(-min(dt, 1.0) / p.time_constant))
            self._last_fed = r[0]

    @property
    def continuous_estimate(self) -> Optional[np.ndarray]:
        """The continuous RLS estimate (None before its first row)."""
        return None if self._rls is None else self._rls.theta.copy()

    def proposal(self, min_rows: int = 250, rel: float = 0.002,
                 abs_tol: Sequence[float] = (0.0, 1e-3, 1e-3)) -> Optional[np.ndarray]:
        """The continuous estimate to apply, or None (too few rows, or no change worth it:
        below ``rel`` of each value and ``abs_tol`` of friction [Nm, Nm s/rad])."""
        rls = self._rls
        if not self.continuous or rls is None or rls.updates < min_rows:
            return None
        new = np.maximum(rls.theta, 0.0)
        tol = np.maximum(rel * np.abs(self.theta), [abs_tol[0] if n == 'load_mass' else (
            abs_tol[1] if n.startswith('friction_coulomb') else abs_tol[2])
            for n in self.names])
        return new if np.any(np.abs(new - self.theta) > tol) else None


def _refused(res: Identification, reason: str) -> Identification:
    return replace(res, ok=False, reason=reason)


def _with_range(res: Identification, rng: np.ndarray) -> Identification:
    return replace(res, q_range=tuple(float(x) for x in rng))
