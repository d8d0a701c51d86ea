"""State, configuration, phases and estimator bookkeeping of the impedance force controller.

The control law itself (paper eqs. 8-14 and the deviations from them) is in ``impedance.py``;
``ImpedanceController`` there adds the cycle (``step``) to :class:`ImpedanceBase`.  Pure
numpy, vectorized over joints, no clock.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from collab_joint_force.core.impedance_estimator import (
    Lag2, OscillationDetector, StiffnessEstimator)
from collab_joint_force.core.impedance_safety import (
    PHASE_CONTACT, PHASE_FREE, PHASE_HOLD, PHASE_ONSET, PHASE_RELEASE, ImpedanceConfig,
    ImpedanceStatus, check_params)


class ImpedanceBase:
    """Everything of the controller but the cycle: construction, ``set_config``, ``reset``,
    status, phase masks, contact onset / loss and the stiffness estimator's windows."""

    def __init__(self, cfg: ImpedanceConfig, n: int, link_length: float = 0.25,
                 side: float | Sequence[float] = 1.0) -> None:
        self.n = int(n)
        self.link_length = float(link_length)
        self.L2 = self.link_length ** 2
        side_arr = np.broadcast_to(np.asarray(side, dtype=float), (self.n,)).copy()
        if not np.all(np.abs(side_arr) == 1.0):
            raise ValueError('side must be +1 or -1 per joint')
        self.side = side_arr
        self._neg_side = -side_arr
        reasons = check_params(cfg, cfg.dt_nominal, self.link_length)
        if reasons:
            raise ValueError('; '.join(reasons))
        self.cfg = cfg
        self._derive()
        self.est = StiffnessEstimator((self.n,), cfg.Kv * self.L2, cfg.k_min * self.L2,
                                      cfg.k_max * self.L2, cfg.est_forget, cfg.est_df_min,
                                      cfg.est_dx_min, cfg.est_window, cfg.est_df_break)
        self.reset(np.zeros(self.n))

    # ------------------------------------------------------------------ configuration
    def _derive(self) -> None:
        c = self.cfg
        self.q_min = np.broadcast_to(np.asarray(c.q_min, dtype=float), (self.n,)).copy()
        self.q_max = np.broadcast_to(np.asarray(c.q_max, dtype=float), (self.n,)).copy()
        self.q_mid, self.q_half = 0.5 * (self.q_max + self.q_min), 0.5 * (self.q_max - self.q_min)
        self._no_flags = np.zeros(self.n, dtype=np.int64)
        self._no_flags.flags.writeable = False
        self.kv_j = c.Kv * self.L2
        self.inv_kd = 1.0 / (c.k_design * self.L2)
        self.adaptive = c.law == 'adaptive'
        self.scheduled = self.adaptive and c.schedule
        self.predict = c.lag_comp == 'predict' and c.obs_wn > 0
        wn = c.obs_wn if c.obs_wn > 0 else 1.0
        self.lag_wn = np.array([[4.0 * wn], [wn], [wn]])
        self.lead = 2.0 * c.obs_zeta / wn
        self.b_over_m = c.B / c.M          # M_s, B_s scale together
        self._shape = (self.n,)

    def set_config(self, cfg: ImpedanceConfig) -> list[str]:
        """Apply new parameters bumplessly (state kept); returns rejection reasons, if any.

        The command stays continuous: the admittance state (qc, qc') is absolute and ``Phi``
        is a velocity, so changing M, B, sigma, Kv or the law only changes the next
        acceleration.  A new ``Kv`` replaces the stiffness prior where nothing was learnt.
        """
        reasons = check_params(cfg, cfg.dt_nominal, self.link_length)
        if reasons:
            return reasons
        old = self.cfg
        self.cfg = cfg
        self._derive()
        self.lag.set_params(self.lag_wn, cfg.obs_zeta)
        e = self.est
        e.k_lo, e.k_hi = cfg.k_min * self.L2, cfg.k_max * self.L2
        e.forget, e.df_min, e.dx_min, e.window, e.df_break = (
            cfg.est_forget, cfg.est_df_min, cfg.est_dx_min, cfg.est_window, cfg.est_df_break)
        if cfg.Kv != old.Kv:
            e.k = np.where(e.samples > 0, e.k, self.kv_j)
            self.k_sched = np.where(e.samples > 0, self.k_sched, self.kv_j)
        e.k = np.minimum(np.maximum(e.k, e.k_lo), e.k_hi)
        self.osc.set_params(cfg.osc_band, cfg.osc_half_max, cfg.osc_count)
        if not self.adaptive:
            self.phi = np.zeros(self.n)
        return []

    def reset(self, q_now: np.ndarray | Sequence[float] | float) -> None:
        """Start in free motion holding ``q_now`` (the measured link angle)."""
        n = self.n
        q0 = np.broadcast_to(np.asarray(q_now, dtype=float), (n,)).copy()
        q0 = np.where(np.isfinite(q0), q0, 0.0)
        self.q_out = np.minimum(np.maximum(q0, self.q_min), self.q_max)
        z = np.zeros(n)
        self.vc = self.phi = self.delta = self.fd_prev = self.ef_prev = self.ef_timer = z
        self.rel_timer = self.vr_prev = self.g_prev = z
        self.est_hold = self.est_open = z
        self.n_onset = np.zeros(n, dtype=np.int64)
        self._set_phase(np.full(n, PHASE_FREE, dtype=np.int8))
        self.rel_origin = self.qr_prev = self.q_prev = self.q_out
        self.tau_prev = z
        self.clamp_prev = np.zeros(n, dtype=np.int64)
        self._clamped = self._ef_timing = self._has_ref = self._est_holding = False
        self._est_dt, self._est_count = 0.0, 0
        self.lag = Lag2((3, n), self.lag_wn, self.cfg.obs_zeta)
        self.lag.y[1:] = self.side * self.q_out
        self._u = np.zeros((3, n))
        self.est.reset(self.kv_j)
        self.k_sched = self.est.k.copy()
        c = self.cfg
        self.osc = OscillationDetector((n,), c.osc_band, c.osc_half_max, c.osc_count)
        self.osc_events = np.zeros(n, dtype=np.int64)
        self.last_status = self._status(z, z, z, z, np.zeros(n, dtype=np.int64),
                                        np.zeros(n, bool), ())

    @property
    def k_env(self) -> np.ndarray:
        """Online environment stiffness estimate [N/m at the link end] (prior: ``Kv``)."""
        return self.est.k / self.L2

    # ------------------------------------------------------------------ helpers
    def _status(self, ef: np.ndarray, ef_c: np.ndarray, fd_eff: np.ndarray, force: np.ndarray,
                clamped: np.ndarray, held: np.ndarray,
                rejected: tuple[str, ...]) -> ImpedanceStatus:
        c = self.cfg
        return ImpedanceStatus(self.phase, ef, ef_c, fd_eff, force, self.phi, clamped, held,
                               rejected, self.est.k, self.k_sched, self.L2,
                               c.B * self.inv_kd if self.scheduled else 0.0, c.B)

    def hold(self, reason: str) -> tuple[np.ndarray, ImpedanceStatus]:
        """Hold the last safe command on every joint (a watchdog: an input went stale).

        The admittance velocity is zeroed so the next ``step`` resumes from rest at the held
        position, without a command jump. Returns ``(q_cmd, status)`` like ``step``.
        """
        return self._hold_all(reason)

    def _hold_all(self, reason: str) -> tuple[np.ndarray, ImpedanceStatus]:
        self.vc = np.zeros(self.n)
        st = self.last_status._replace(held=np.ones(self.n, bool), rejected=(reason,),
                                       clamped=np.zeros(self.n, dtype=np.int64),
                                       phase=self.phase)
        return self.q_out.copy(), st

    def _set_phase(self, ph: np.ndarray) -> None:
        """Store the phase and the per-phase masks and counts the cycle uses."""
        self.phase = ph
        self._free = ph == PHASE_FREE
        self._rel = ph == PHASE_RELEASE
        self._onset = ph == PHASE_ONSET
        self._contact = ph == PHASE_CONTACT
        self._hold = ph == PHASE_HOLD
        self._tracking = self._onset | self._contact
        self._force_mask = self._tracking | self._rel
        self._counts = tuple(int(np.count_nonzero(m)) for m in (
            self._free, self._rel, self._onset, self._hold))

    def _vec(self, x: Any) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        return a if a.shape == (self.n,) else np.broadcast_to(a, (self.n,))

    def _transitions(self, ph: np.ndarray, flag: np.ndarray, hold: np.ndarray, F: np.ndarray,
                     xq: np.ndarray, fd: np.ndarray, delta: np.ndarray,
                     d_pre: np.ndarray) -> tuple[np.ndarray, ...]:
        """Contact onset (bumpless, ramped ``Fd``) and loss (-> release), per joint."""
        c, lag = self.cfg, self.lag
        start = flag & ~self._tracking & ~hold
        lost = ~flag & self._tracking & ~hold
        if np.count_nonzero(start):
            # predictor restart: H(x_link) made consistent with the measured force, which is
            # still catching up at rate F': y = x - lead F' / k, y' = F' / k
            fdot = lag.yd[0]
            kk = self.k_sched
            lag.y[2] = np.where(start, xq - self.lead * fdot / kk, lag.y[2])
            lag.yd[2] = np.where(start, fdot / kk, lag.yd[2])
            # ramp Fd in from the force predicted at onset (bumpless: ef_ctrl starts near 0)
            f_pred = F + kk * (self.side * self.q_out - lag.y[2]) if self.predict else F
            f0 = np.minimum(np.maximum(f_pred, 0.0), fd)
            delta = np.where(start, fd - f0, delta)
            d_pre = np.where(start, delta, d_pre)
            if c.onset_stop:
                self.vc = np.where(start, 0.0, self.vc)
            self.phi = np.where(start, 0.0, self.phi)
            self.est_hold = np.where(start, c.est_holdoff, self.est_hold)
            self.est_open = np.where(start, c.est_open_time, self.est_open)
            self.n_onset = np.where(start, self.est.samples, self.n_onset)
            self._est_holding = c.est_holdoff > 0.0
            ph = np.where(start, PHASE_ONSET, ph).astype(np.int8)
        if np.count_nonzero(lost):
            ph = np.where(lost, PHASE_RELEASE, ph).astype(np.int8)
            self.rel_timer = np.where(lost, 0.0, self.rel_timer)
        return ph, delta, d_pre

    def _estimate(self, F: np.ndarray, x_f: np.ndarray, dfd_ok: np.ndarray, dt: float,
                  hold: np.ndarray, nbad: int) -> None:
        """Stiffness estimator update (every ``est_every`` cycles) and its learning windows.

        The estimate learns for ``est_open_time`` after an onset, after a stiffness change
        (force change without motion) and while ``Fd`` moves; otherwise it is frozen, so a
        surface moving under a constant force cannot drag it.  The observer's lag around the
        touch is nonlinear (the pre-touch motion is in the lagged position): estimates of the
        first ``est_holdoff`` seconds read low, count ``est_onset_bias`` times and are then
        forgotten.
        """
        c, e = self.cfg, self.est
        edt = self._est_dt
        act = self._tracking & (F > c.est_f_gate)
        if nbad:
            act = act & ~hold
        self.est_open = np.where(np.abs(dfd_ok) > c.est_fd_rate * dt, c.est_open_time,
                                 self.est_open - edt)
        e.update(x_f, F, act, edt, self.est_open > 0.0)
        if e.brk is not None:
            self.est_open = np.where(e.brk, c.est_open_time, self.est_open)
        if self._est_holding:
            self.est_hold = self.est_hold - edt
            ended = (self.est_hold <= 0.0) & (self.est_hold > -edt)
            if np.count_nonzero(ended):
                e.restart(ended, e.k)
            self._est_holding = bool(np.count_nonzero(self.est_hold > 0.0))
        self._est_dt, self._est_count = 0.0, 0
