"""The impedance force controller's state, its constants and the per-cycle record.

The law's cycle (``ImpedanceController.step``) is a sequence of stages (:mod:`.stages`,
:mod:`.admittance`, :mod:`.envelope`, then :func:`commit`, which stores the cycle's results as
the state the next one starts from), each a function over

* :class:`LawConstants`: what the configuration fixes (``derive``, again on ``set_config``);
* :class:`ImpedanceState`: every per-joint array the law carries from one cycle to the next
  (one record, like ros2_controllers' ``AdmittanceState``), built by :func:`initial_state`;
* :class:`Cycle`: the values one cycle computes and passes from stage to stage; a field is
  unset (``AttributeError`` when read) until the stage that computes it has run.

Pure numpy, vectorized over joints, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np

from .environment import SurfaceEKF
from .estimator import Lag2, OscillationDetector, StiffnessEstimator
from .config import ImpedanceConfig
from .status import PHASE_CONTACT, PHASE_FREE, PHASE_HOLD, PHASE_ONSET, PHASE_RELEASE


@dataclass(slots=True, eq=False)
class LawConstants:
    """Derived once per configuration: ``cfg`` and what follows from it, ``n`` and ``side``.

    ``kv_j = Kv L^2`` (nominal stiffness, joint space), ``inv_kd = 1 / (k_design L^2)``,
    ``lag_wn`` the lag model's bandwidths per row (``4 obs_wn``, ``obs_wn``, ``obs_wn``,
    ``4 obs_wn``),
    ``lead = 2 obs_zeta / obs_wn`` (the lag model's delay), ``b_over_m = B / M`` (M_s and B_s
    scale together), ``q_mid``, ``q_half`` the position range's centre and half width.
    """

    cfg: ImpedanceConfig
    n: int
    L2: float
    side: np.ndarray
    neg_side: np.ndarray
    shape: tuple
    q_min: np.ndarray
    q_max: np.ndarray
    q_mid: np.ndarray
    q_half: np.ndarray
    no_flags: np.ndarray
    kv_j: float
    inv_kd: float
    adaptive: bool
    scheduled: bool
    predict: bool
    lag_wn: np.ndarray
    lead: float
    b_over_m: float


def derive(cfg: ImpedanceConfig, n: int, L2: float, side: np.ndarray) -> LawConstants:
    """The :class:`LawConstants` of ``cfg`` for ``n`` joints of squared link length ``L2``."""
    q_min = np.broadcast_to(np.asarray(cfg.q_min, dtype=float), (n,)).copy()
    q_max = np.broadcast_to(np.asarray(cfg.q_max, dtype=float), (n,)).copy()
    no_flags = np.zeros(n, dtype=np.int64)
    no_flags.flags.writeable = False
    wn = cfg.obs_wn if cfg.obs_wn > 0 else 1.0
    adaptive = cfg.law == 'adaptive'
    return LawConstants(
        cfg=cfg, n=n, L2=L2, side=side, neg_side=-side, shape=(n,), q_min=q_min, q_max=q_max,
        q_mid=0.5 * (q_max + q_min), q_half=0.5 * (q_max - q_min), no_flags=no_flags,
        kv_j=cfg.Kv * L2, inv_kd=1.0 / (cfg.k_design * L2), adaptive=adaptive,
        scheduled=adaptive and cfg.schedule, predict=cfg.lag_comp == 'predict' and cfg.obs_wn > 0,
        lag_wn=np.array([[4.0 * wn], [wn], [wn], [4.0 * wn]]), lead=2.0 * cfg.obs_zeta / wn,
        b_over_m=cfg.B / cfg.M)


@dataclass(slots=True, eq=False)
class ImpedanceState:
    """Everything the law remembers, per joint (arrays of shape ``(n,)`` unless noted).

    Command: ``q_out`` the last command (qc) [rad], ``vc`` its velocity (qc'), ``phi`` the
    adaptive damping term Phi [rad/s], ``clamp_prev`` last cycle's ``CLAMP_*`` flags,
    ``clamped`` any of them set.  Desired force: ``fd_prev`` last Fd, ``delta`` the part of
    an Fd step still being ramped in, ``g_prev`` last rate-limited Fd'.  Previous inputs:
    ``q_prev``, ``tau_prev``, ``qr_prev`` (``has_ref``: a reference was seen), ``vr_prev``
    the reference velocity qr', ``ef_prev`` the force error the law integrated.  Phase:
    ``phase`` (``PHASE_*``) and its masks ``in_free``, ``in_release``, ``in_onset``,
    ``in_contact``, ``in_hold``, ``tracking`` (onset or contact), ``force_mask`` (tracking or
    release), ``counts`` (joints free, release, onset, hold), ``rel_timer`` time in release,
    ``rel_origin`` the last command with a firm force, ``ef_timer`` time over ``ef_max``
    (``ef_timing``: any running).  Stiffness: ``est`` the estimator (kept across resets),
    ``k_sched`` the stiffness the gains use [Nm/rad], ``est_dt``, ``est_count`` time and
    cycles since the estimator's last update, ``est_open`` its learning window, ``est_hold``
    the onset hold-off (``est_holding``: any running), ``n_onset`` the estimator's sample
    count at onset, ``k_onset`` the scheduled stiffness then, ``learnt`` a contact has lasted
    ``est_open_time`` (its stiffness was learnt), ``recontact`` one had when this contact
    began.  Lag model: ``lag`` (rows: force, link angle, link angle restarted at
    onset, the lagged link angle filtered like the force) and its input buffer ``u`` (4, n).
    Guard: ``osc`` the oscillation detector, ``osc_events`` its firings per joint.  Surface
    velocity: ``ve`` the estimate [rad/s, +side], 0 outside contact, ``ve_var`` the variance
    of its input about it [(rad/s)^2], ``ve_used`` what was fed forward last cycle,
    ``since_onset`` the
    time since the last onset, not counted while every joint is free [s].  Guarded approach:
    ``approach`` the speed limit in force per joint (0: none), ``guarding`` any.  Expectation
    (:mod:`.expect`): ``exp_lag`` the observer-lag model of the desired force, ``exp_force``
    the force the contact loop is expected to make (before that lag), ``exp_run``
    the joints it runs on (tracking or held), ``expected`` the external torque expected of the
    observer [Nm, the estimate's sign], ``exp_band`` the expectation's own uncertainty along the
    contact [Nm, >= 0] and the nominal expectation it was last judged against [Nm] (rows; None:
    none yet) (:func:`.expect.model_band`), ``exp_open`` the joints whose expectation was the
    force measured last cycle (a first contact not learnt yet; None: none), ``env_uncertainty``
    an explicit surface estimate's uncertainty for it (:class:`.expect.EnvUncertainty`; None:
    none).
    """

    q_out: np.ndarray
    vc: np.ndarray
    phi: np.ndarray
    clamp_prev: np.ndarray
    clamped: bool
    fd_prev: np.ndarray
    delta: np.ndarray
    g_prev: np.ndarray
    q_prev: np.ndarray
    tau_prev: np.ndarray
    qr_prev: np.ndarray
    has_ref: bool
    vr_prev: np.ndarray
    ef_prev: np.ndarray
    rel_timer: np.ndarray
    rel_origin: np.ndarray
    ef_timer: np.ndarray
    ef_timing: bool
    est: StiffnessEstimator
    k_sched: np.ndarray
    est_dt: float
    est_count: int
    est_open: np.ndarray
    est_hold: np.ndarray
    est_holding: bool
    n_onset: np.ndarray
    lag: Lag2
    u: np.ndarray
    osc: OscillationDetector
    osc_events: np.ndarray
    ve: np.ndarray
    ve_var: np.ndarray
    ve_used: np.ndarray
    since_onset: np.ndarray
    learnt: np.ndarray
    recontact: np.ndarray
    k_onset: np.ndarray
    approach: np.ndarray
    guarding: bool
    exp_lag: Lag2
    exp_force: np.ndarray
    exp_run: np.ndarray
    expected: np.ndarray
    env: Any = None           # the surface EKF (SurfaceEKF, issue 23)
    eff_lag: Any = None       # the joint torque through the observer-lag model (Lag2)
    eff_started: bool = False
    env_w: Any = None         # the command's weight on the surface's (0: the admittance's)
    env_u: Any = None         # the integral of the remaining force error [Nm]
    env_gap: Any = None       # re-contact: the command's offset from the surface [rad]
    env_gap_set: Any = None
    environment: Any = None   # the published estimate (SurfaceSnapshot), None before a touch
    env_any: bool = False     # some joint has a surface estimate
    env_pair: Any = None      # the last time-aligned pair (x_m, F_m) the estimate saw
    phase: np.ndarray = None  # type: ignore[assignment]
    in_free: np.ndarray = None  # type: ignore[assignment]
    in_release: np.ndarray = None  # type: ignore[assignment]
    in_onset: np.ndarray = None  # type: ignore[assignment]
    in_contact: np.ndarray = None  # type: ignore[assignment]
    in_hold: np.ndarray = None  # type: ignore[assignment]
    tracking: np.ndarray = None  # type: ignore[assignment]
    force_mask: np.ndarray = None  # type: ignore[assignment]
    counts: tuple = ()
    exp_band: Optional[np.ndarray] = None
    exp_open: Optional[np.ndarray] = None
    env_uncertainty: Optional[Any] = None

    def set_phase(self, ph: np.ndarray) -> None:
        """Store the phase and the per-phase masks and counts the stages use."""
        self.phase = ph
        self.in_free = ph == PHASE_FREE
        self.in_release = ph == PHASE_RELEASE
        self.in_onset = ph == PHASE_ONSET
        self.in_contact = ph == PHASE_CONTACT
        self.in_hold = ph == PHASE_HOLD
        self.tracking = self.in_onset | self.in_contact
        self.force_mask = self.tracking | self.in_release
        self.counts = tuple(int(np.count_nonzero(m)) for m in (
            self.in_free, self.in_release, self.in_onset, self.in_hold))


def initial_state(p: LawConstants, est: StiffnessEstimator, q_now: Any) -> ImpedanceState:
    """Free motion holding ``q_now`` (non-finite entries read 0, clamped to the range).

    ``est`` is reset to the prior ``Kv``; the gains start on it.
    """
    n, c = p.n, p.cfg
    q0 = np.broadcast_to(np.asarray(q_now, dtype=float), (n,)).copy()
    q0 = np.where(np.isfinite(q0), q0, 0.0)
    q_out = np.minimum(np.maximum(q0, p.q_min), p.q_max)
    z = np.zeros(n)
    wn = c.obs_wn if c.obs_wn > 0 else 1.0
    lag = Lag2((4, n), p.lag_wn, c.obs_zeta)
    lag.y[1:] = p.side * q_out
    est.reset(p.kv_j)
    st = ImpedanceState(
        q_out=q_out, vc=z, phi=z, clamp_prev=np.zeros(n, dtype=np.int64), clamped=False,
        fd_prev=z, delta=z, g_prev=z, q_prev=q_out, tau_prev=z, qr_prev=q_out, has_ref=False,
        vr_prev=z, ef_prev=z, rel_timer=z, rel_origin=q_out, ef_timer=z, ef_timing=False,
        est=est, k_sched=est.k.copy(), est_dt=0.0, est_count=0, est_open=z, est_hold=z,
        est_holding=False, n_onset=np.zeros(n, dtype=np.int64), lag=lag, u=np.zeros((4, n)),
        osc=OscillationDetector((n,), c.osc_band, c.osc_half_max, c.osc_count),
        osc_events=np.zeros(n, dtype=np.int64), ve=z, ve_var=z, ve_used=z, since_onset=z,
        learnt=np.zeros(n, bool), recontact=np.zeros(n, bool), k_onset=z,
        approach=z, guarding=False, exp_lag=Lag2((n,), wn, c.obs_zeta),
        exp_force=z, exp_run=np.zeros(n, bool), expected=z)
    st.env = make_env(c, n, L2=p.L2)
    st.eff_lag = Lag2((n,), wn, c.obs_zeta)
    st.env_w, st.env_u, st.env_gap = z, z, z
    st.env_gap_set = np.zeros(n, bool)
    st.set_phase(np.full(n, PHASE_FREE, dtype=np.int8))
    return st


def make_env(c: ImpedanceConfig, n: int, L2: float) -> SurfaceEKF:
    """The surface EKF of ``c`` (:mod:`.environment`) for ``n`` joints."""
    return SurfaceEKF(n, c.env_q_jerk, c.env_q_logk, c.env_r, c.env_alpha,
                      math.log(c.k_min * L2), math.log(c.k_max * L2))


class Cycle:
    """The values of one cycle, written by the stage named and read by the later ones.

    Inputs (``read_inputs``): ``q``, ``tau``, ``fd`` (clamped to [0, fd_max]), ``qr``,
    ``flag``, ``total`` (their sum: finite iff all are), ``nbad`` (joints with a non-finite
    input), ``hold`` (joints whose output is frozen: given up or bad input), ``rejected``,
    ``F = -s tau`` (measured force), ``xq = s q``.  Fd ramp: ``dfd_ok`` the rate-limited Fd
    increment, ``delta`` the part still ramped in.  Phases:
    ``changed`` (mask of joints whose phase changed, or None), ``n_free``, ``n_rel``,
    ``fd_eff = fd - delta``; the guarded approach may lower ``qr``.  Lag model: ``y`` (rows
    of ``H``).  Stiffness: ``k_s``.  Surface velocity: ``ve`` (x coordinates, or None: off).
    Force errors: ``ef``, ``ef_c``, ``g_ff``.  The surface (:mod:`.surface`): ``effort``
    the joint torque (or None), ``env_x``, ``env_v`` the predicted surface, ``env_k``,
    ``env_hand``.  Gains: ``m_s``, ``b_s``, ``vr``, ``vr_prev``,
    ``qr_prev``, ``ar``.  Phi: ``phi``, ``sp = s Phi``.  Integration: ``qc``, ``vc``.  Release
    travel: ``over`` (mask or None).  Clamps: ``q_out``, ``v_out``, ``flags``.
    """

    __slots__ = ('q', 'tau', 'fd', 'qr', 'flag', 'total', 'nbad', 'hold', 'rejected', 'F',
                 'xq', 'dfd_ok', 'delta', 'changed', 'n_free', 'n_rel', 'fd_eff',
                 'y', 'k_s', 've', 'ef', 'ef_c', 'g_ff', 'm_s', 'b_s', 'vr', 'vr_prev', 'qr_prev',
                 'ar', 'phi', 'sp', 'qc', 'vc', 'over', 'q_out', 'v_out', 'flags', 'effort',
                 'env_x', 'env_v', 'env_k', 'env_hand')


def commit(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float = 0.0) -> None:
    """Store the cycle's command, Phi and inputs as the state the next cycle starts from;
    the Fd ramp is dropped on joints no longer tracking (``dt`` unused: the stage signature)."""
    st.q_out, st.vc, st.phi = cy.q_out, cy.v_out, cy.phi
    delta = cy.delta
    if cy.changed is not None or cy.n_free or cy.n_rel:
        delta = delta * st.tracking
    st.delta = delta
    st.fd_prev, st.ef_prev, st.qr_prev, st.vr_prev = cy.fd, cy.ef_c, cy.qr, cy.vr
    st.clamp_prev = cy.flags
