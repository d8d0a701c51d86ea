"""Construction, configuration, reset and status of the impedance force controller.

The control law (paper eqs. 8-14 and the deviations from them) is in ``impedance.py``, its
cycle's stages in ``impedance_stages`` and ``impedance_output``, the state they work on in
``impedance_state``; ``ImpedanceController`` adds the cycle (``step``) to
:class:`ImpedanceBase`.  Pure numpy, vectorized over joints, no clock.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .config import check_params, ImpedanceConfig, LINK_LENGTH, SURFACE_SIDE
from .estimator import StiffnessEstimator
from .integration import clamp_output
from .state import ImpedanceState, LawConstants, derive, initial_state
from .status import ImpedanceStatus


def _state_view(name: str, doc: str) -> property:
    return property(lambda self: getattr(self.state, name), doc=doc)


class ImpedanceBase:
    """Everything of the controller but the cycle: construction, ``set_config``, ``reset``,
    ``hold`` and the status record.

    ``cfg``; ``consts`` (:class:`LawConstants`) and ``state`` (:class:`ImpedanceState`), the
    stages' arguments; read-only views of the state: ``q_out``, ``vc``, ``phi``, ``phase``,
    ``est``, ``k_sched``, ``osc_events``, ``lag``, ``osc``, ``delta``.
    """

    q_out = _state_view('q_out', 'Last position command [rad].')
    vc = _state_view('vc', 'Admittance velocity dqc/dt [rad/s].')
    phi = _state_view('phi', 'Adaptive damping term Phi [rad/s].')
    phase = _state_view('phase', 'Phase per joint (``PHASE_*``).')
    est = _state_view('est', 'The stiffness estimator (``StiffnessEstimator``).')
    k_sched = _state_view('k_sched', 'Stiffness the gains are scheduled on [Nm/rad].')
    osc_events = _state_view('osc_events', 'Oscillation-guard firings per joint.')
    lag = _state_view('lag', 'Observer-lag model ``H`` (``Lag2``, rows force, angle, '
                      'angle restarted at onset).')
    osc = _state_view('osc', 'The oscillation detector.')
    delta = _state_view('delta', 'Part of an Fd step still ramped in [Nm].')

    def __init__(self, cfg: ImpedanceConfig, n: int, link_length: float = LINK_LENGTH,
                 side: float | Sequence[float] = SURFACE_SIDE) -> None:
        self.n = int(n)
        self.link_length = float(link_length)
        self.L2 = self.link_length ** 2
        side_arr = np.broadcast_to(np.asarray(side, dtype=float), (self.n,)).copy()
        if not np.all(np.abs(side_arr) == 1.0):
            raise ValueError('side must be +1 or -1 per joint')
        self.side = side_arr
        reasons = check_params(cfg, cfg.dt_nominal, self.link_length)
        if reasons:
            raise ValueError('; '.join(reasons))
        self.cfg = cfg
        self.consts: LawConstants = derive(cfg, self.n, self.L2, self.side)
        self._est = StiffnessEstimator((self.n,), cfg.Kv * self.L2, cfg.k_min * self.L2,
                                       cfg.k_max * self.L2, cfg.est_forget, cfg.est_df_min,
                                       cfg.est_dx_min, cfg.est_window, cfg.est_df_break)
        self.reset(np.zeros(self.n))

    @property
    def q_min(self) -> np.ndarray:
        return self.consts.q_min

    @property
    def q_max(self) -> np.ndarray:
        return self.consts.q_max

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
        p = self.consts = derive(cfg, self.n, self.L2, self.side)
        st = self.state
        st.lag.set_params(p.lag_wn, cfg.obs_zeta)
        st.exp_lag.set_params(cfg.obs_wn if cfg.obs_wn > 0 else 1.0, cfg.obs_zeta)
        e = st.est
        e.k_lo, e.k_hi = cfg.k_min * self.L2, cfg.k_max * self.L2
        e.forget, e.df_min, e.dx_min, e.window, e.df_break = (
            cfg.est_forget, cfg.est_df_min, cfg.est_dx_min, cfg.est_window, cfg.est_df_break)
        if cfg.Kv != old.Kv:
            e.k = np.where(e.samples > 0, e.k, p.kv_j)
            st.k_sched = np.where(e.samples > 0, st.k_sched, p.kv_j)
        e.k = np.minimum(np.maximum(e.k, e.k_lo), e.k_hi)
        st.osc.set_params(cfg.osc_band, cfg.osc_half_max, cfg.osc_count)
        if not p.adaptive:
            st.phi = np.zeros(self.n)
        return []

    def reset(self, q_now: np.ndarray | Sequence[float] | float) -> None:
        """Start in free motion holding ``q_now`` (the measured link angle)."""
        self.state: ImpedanceState = initial_state(self.consts, self._est, q_now)
        z = np.zeros(self.n)
        self.last_status = self._status(z, z, z, z, np.zeros(self.n, dtype=np.int64),
                                        np.zeros(self.n, bool), ())

    @property
    def k_env(self) -> np.ndarray:
        """Online environment stiffness estimate [N/m at the link end] (prior: ``Kv``)."""
        return self.state.est.k / self.L2

    def _status(self, ef: np.ndarray, ef_c: np.ndarray, fd_eff: np.ndarray, force: np.ndarray,
                clamped: np.ndarray, held: np.ndarray,
                rejected: tuple[str, ...]) -> ImpedanceStatus:
        c, p, st = self.cfg, self.consts, self.state
        return ImpedanceStatus(st.phase, ef, ef_c, fd_eff, force, st.phi, clamped, held,
                               rejected, st.est.k, st.k_sched, self.L2,
                               c.B * p.inv_kd if p.scheduled else 0.0, c.B, st.approach,
                               st.expected)

    def hold(self, reason: str) -> tuple[np.ndarray, ImpedanceStatus]:
        """Hold the last safe command on every joint (a watchdog: an input went stale).

        The admittance velocity is zeroed so the next ``step`` resumes from rest at the held
        position, without a command jump. Returns ``(q_cmd, status)`` like ``step``.
        """
        return self._hold_all(reason)

    def command(self, dt: float, target: np.ndarray,
                reason: str) -> tuple[np.ndarray, ImpedanceStatus]:
        """Send ``target`` instead of the law's output (a collision reaction), through the
        envelope: ``clamp_output`` (step ``min(step_max, v_max dt)``, ``[q_min, q_max]``)
        from the last command; a non-finite target entry keeps that joint's command.

        The law's state is left at rest at the command sent (``vc = 0``, phase unchanged), so
        ``reset(q_out)`` afterwards restarts it there without a jump. Returns ``(q_cmd,
        status)`` like ``step``, ``held`` set and ``rejected = (reason,)``.
        """
        st, p, c = self.state, self.consts, self.cfg
        dt = min(float(dt), c.dt_max) if dt > 0.0 else c.dt_nominal
        target = np.where(np.isfinite(target), target, st.q_out)
        q_out, _v, flags = clamp_output(np.asarray(target, dtype=float), np.zeros(self.n),
                                        st.q_out, dt, p.q_min, p.q_max, c.v_max, c.step_max)
        st.q_out = q_out
        st.vc = np.zeros(self.n)
        self.last_status = self.last_status._replace(
            held=np.ones(self.n, bool), rejected=(reason,), clamped=flags, phase=st.phase)
        return q_out.copy(), self.last_status

    def adopt(self, q_cmd: np.ndarray, reason: str) -> tuple[np.ndarray, ImpedanceStatus]:
        """The command sent was ``q_cmd``, not the law's (the final safety stage,
        ``core.law.safety``, changed it): the law continues from it at rest (``vc = 0``);
        ``held`` where it differs, ``rejected = (reason,)``. Returns ``(q_cmd, status)``."""
        st = self.state
        q = np.array(q_cmd, dtype=float)
        held = q != st.q_out
        st.q_out, st.vc = q, np.zeros(self.n)
        self.last_status = self.last_status._replace(held=held, rejected=(reason,))
        return q.copy(), self.last_status

    def _hold_all(self, reason: str) -> tuple[np.ndarray, ImpedanceStatus]:
        st = self.state
        st.vc = np.zeros(self.n)
        status = self.last_status._replace(held=np.ones(self.n, bool), rejected=(reason,),
                                           clamped=np.zeros(self.n, dtype=np.int64),
                                           phase=st.phase)
        return st.q_out.copy(), status
