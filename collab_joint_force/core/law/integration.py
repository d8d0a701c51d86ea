"""The law's cycle, second half: gains, Phi, integration, travel bound, clamps, give-up.

Stages as in ``impedance_stages`` (same arguments: constants ``p``, state ``st``, cycle
record ``cy``, ``dt``), called after those, in the order of this module, by
``ImpedanceController.step``; :func:`commit` stores the cycle's results in the state.
:func:`clamp_output` (used by :func:`clamps_and_backoff`) applies the step-per-cycle /
velocity and position limits and returns the velocity consistent with the clamped motion
(back-calculation anti-windup). Pure numpy, no clock.
"""

from __future__ import annotations

import numpy as np

from .state import Cycle, ImpedanceState, LawConstants
from .status import CLAMP_POS, CLAMP_STEP, CLAMP_TRAVEL, CLAMP_VEL, PHASE_HOLD


def gains_and_reference(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Admittance gains and the reference velocity (Jung's ``qr = qe + Fd / k``):

        scheduled:  M_s = M k_s / k_design,  B_s = B k_s / k_design,
                    qr' = s (g_ff / k_s + ve)      (ve: the surface's velocity, or 0)
        otherwise:  M_s = M,  B_s = B,  qr' = s g_ff / Kv

    (unscaled gains in free motion).  Free joints follow the reference ``qd``:
    ``qr' = (qd(k) - qd(k-1)) / dt``, 0 if faster than ``v_max`` (a step: no feedforward);
    release joints get none.  Consistent discretization: errors at the start of the step
    against the previous reference, acceleration feedforward ``qr'' = (qr'(k) - qr'(k-1)) /
    dt`` (``qr'(k-1) = qr'(k)`` where the phase changed): an admittance on its reference
    stays exactly on it.
    """
    c, s = p.cfg, p.side
    free = st.in_free
    if p.scheduled:
        scale = cy.k_s * p.inv_kd
        if cy.n_free:
            scale = np.where(free, 1.0, scale)
        cy.m_s, cy.b_s = c.M * scale, c.B * scale
        vr = s * cy.g_ff / cy.k_s
        if cy.ve is not None:
            vr = vr + s * cy.ve
    else:
        cy.m_s, cy.b_s = c.M, c.B
        vr = s * cy.g_ff * (1.0 / p.kv_j)
    if cy.n_free or cy.n_rel:   # a reference faster than v_max is a step: no feedforward
        v_ref = (cy.qr - st.qr_prev) / dt
        v_ref = v_ref * (np.abs(v_ref) <= c.v_max)
        vr = np.where(free, v_ref, vr * st.tracking)
    vr_prev = st.vr_prev
    if cy.changed is not None:
        vr_prev = np.where(cy.changed, vr, vr_prev)
    cy.vr, cy.vr_prev, cy.qr_prev = vr, vr_prev, st.qr_prev
    cy.ar = (vr - vr_prev) / dt


def adaptive_damping(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float = 0.0) -> None:
    """Adaptive damping Phi (Duan et al. 2018; Jung, Hsia, Bonitz 2004, paper ref. [15]),
    integrated conditionally (``dt`` unused: the stage signature of
    :data:`collab_joint_force.core.law.controller.STAGES`):

        Phi(k) = clip(Phi(k-1) + grow sigma ef_c(k-1) / B_s, +-phi_max)

    ``grow``: in contact and near the target (``|ef_c(k-1)| < phi_band``) or unwinding
    (``ef_c(k-1) s Phi < 0``), and not clamped last cycle; Phi = 0 in free motion and for
    the constant law (``sp = s Phi``).
    """
    c, s = p.cfg, p.side
    phi = st.phi
    if p.adaptive:
        efp = st.ef_prev
        near = np.abs(efp) < c.phi_band
        if np.count_nonzero(near) == p.n:
            grow = st.in_contact
        else:
            grow = st.in_contact & (near | (efp * phi * s < 0.0))
        if st.clamped:
            grow = grow & (st.clamp_prev == 0)
        phi = phi + grow * (c.sigma * efp / cy.b_s)
        phi = np.minimum(np.maximum(phi, -c.phi_max), c.phi_max)
        if cy.n_free:
            phi = phi * ~st.in_free
        cy.sp = s * phi
    else:
        cy.sp = 0.0
    cy.phi = phi


def integrate(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The admittance: paper eq. 11 with K = 0 (eq. 13) in contact, eq. 12 in free motion,
    solved for qc'' and integrated by semi-implicit Euler:

        M_s (qc'' - qr'') + B_s (qc' - qr' - s Phi) + K (qc - qr) = s ef_c   (K only free)
        qc'(k) = qc'(k-1) + qc'' dt,   qc(k) = qc(k-1) + qc'(k) dt
    """
    c = p.cfg
    qc = st.q_out
    acc = cy.ar + (p.side * cy.ef_c) / cy.m_s - p.b_over_m * (st.vc - cy.vr_prev - cy.sp)
    if cy.n_free:
        acc = acc - (c.K_free * st.in_free) * (qc - cy.qr_prev) / cy.m_s
    vc = st.vc + acc * dt
    cy.vc = vc
    cy.qc = qc + vc * dt


def release_travel_bound(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Bounded extra travel: in contact and release the command stays within
    ``release_travel`` beyond ``rel_origin``, the last command with at least a quarter of the
    desired force (``F >= Fd_eff / 4``), so the surface going away cannot make the command
    run off: ``s (qc - rel_origin) <= release_travel``, the velocity back-calculated
    (``over``: the joints bounded, or None)."""
    s = p.side
    firm = cy.F >= 0.25 * cy.fd_eff
    if cy.n_free:
        firm = firm | st.in_free
    over = None
    if np.count_nonzero(firm) == p.n:   # the step limit is below release_travel
        st.rel_origin = st.q_out
    else:
        st.rel_origin = np.where(firm, st.q_out, st.rel_origin)
        bound = st.rel_origin + s * p.cfg.release_travel
        over = st.force_mask & (s * (cy.qc - bound) > 0.0)
        if np.count_nonzero(over):
            cy.qc = np.where(over, bound, cy.qc)
            cy.vc = np.where(over, (cy.qc - st.q_out) / dt, cy.vc)
        else:
            over = None
    cy.over = over


def clamp_output(q_new: np.ndarray, v_new: np.ndarray, q_prev: np.ndarray, dt: float,
                 q_min: np.ndarray, q_max: np.ndarray, v_max: float,
                 step_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Limit a command: step per cycle ``min(step_max, v_max dt)``, then position limits.

    Returns ``(q_out, v_out, flags)``; ``v_out`` is the velocity consistent with the clamped
    motion (back-calculation anti-windup: the caller writes both into the admittance state).
    ``v_new`` must be the velocity that moved ``q_prev`` to ``q_new`` (``q_new = q_prev +
    v_new dt``), so that a step within the limit implies a velocity within the limit.
    """
    step = min(step_max, v_max * dt)
    dq = q_new - q_prev
    if not (np.count_nonzero(np.abs(dq) > step) or np.count_nonzero(q_new < q_min)
            or np.count_nonzero(q_new > q_max)):
        return q_new, v_new, np.zeros(q_new.shape, dtype=np.int64)
    dq_c = np.minimum(np.maximum(dq, -step), step)
    q_out = np.minimum(np.maximum(q_prev + dq_c, q_min), q_max)
    moved = dq_c != dq
    flags = np.where(moved, CLAMP_STEP if step_max < v_max * dt else CLAMP_VEL, 0)
    at_lim = q_out != q_prev + dq_c
    flags = flags | np.where(at_lim, CLAMP_POS, 0)
    v_out = np.where(at_lim, 0.0, np.where(moved, (q_out - q_prev) / dt, v_new))
    return q_out, v_out, flags


def clamps_and_backoff(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Safety clamps (``clamp_output``: step ``min(step_max, v_max dt)``, position range),
    back-calculated into the admittance state (anti-windup); held joints keep their output
    at rest.  Given up (hold): back away from the surface at ``backoff_speed`` while the
    measured force exceeds Fd (``q <- clip(q - s backoff_speed dt)``), then hold (the
    command that gave up may be deep inside); not blind: a joint whose input is bad this
    cycle stays.  Sets ``q_out``, ``v_out``, ``flags`` (``CLAMP_*``) and ``st.clamped``.
    """
    c, qc, hold = p.cfg, cy.qc, cy.hold
    step = min(c.step_max, c.v_max * dt)
    outside = (np.abs(qc - st.q_out) > step) | (np.abs(qc - p.q_mid) > p.q_half)
    if np.count_nonzero(outside):
        q_out, v_out, flags = clamp_output(qc, cy.vc, st.q_out, dt, p.q_min, p.q_max,
                                           c.v_max, c.step_max)
    else:
        q_out, v_out, flags = qc, cy.vc, p.no_flags
    if cy.over is not None:
        flags = flags | (CLAMP_TRAVEL * cy.over)
    if st.counts[3] or cy.nbad:
        q_out = np.where(hold, st.q_out, q_out)
        v_out = np.where(hold, 0.0, v_out)
        flags = flags * ~hold
        if st.counts[3]:
            back = st.in_hold & (cy.F > cy.fd)
            if cy.nbad:
                back = back & np.isfinite(cy.total)
            if np.count_nonzero(back):
                q_back = np.minimum(np.maximum(st.q_out - p.side * (c.backoff_speed * dt),
                                               p.q_min), p.q_max)
                q_out = np.where(back, q_back, q_out)
    st.clamped = bool(np.count_nonzero(flags))
    cy.q_out, cy.v_out, cy.flags = q_out, v_out, flags


def give_up(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Give up (phase hold, ``rejected += ('ef_max',)``) where ``|ef| > ef_max`` has lasted
    longer than ``ef_max_time`` while tracking; the hold latches until ``reset``."""
    c = p.cfg
    big = np.abs(cy.ef) > c.ef_max
    if st.ef_timing or np.count_nonzero(big):
        st.ef_timer = (st.ef_timer + dt) * (big & st.tracking)
        st.ef_timing = bool(np.count_nonzero(st.ef_timer))
        gave = st.ef_timer > c.ef_max_time
        if np.count_nonzero(gave):
            st.set_phase(np.where(gave, PHASE_HOLD, st.phase).astype(np.int8))
            cy.rejected = cy.rejected + ('ef_max',)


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
