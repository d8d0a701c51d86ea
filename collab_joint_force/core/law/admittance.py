"""The admittance (paper eqs. 11-13): gains, reference velocity, adaptive damping, integration.

Stages of ``ImpedanceController.step`` (:data:`~.controller.STAGES`), each ``stage(p, st, cy,
dt)`` on the constants ``p`` (:class:`LawConstants`), the state ``st`` (:class:`ImpedanceState`)
and the cycle record ``cy`` (:class:`Cycle`), run after those of :mod:`.stages` (which have
computed the predicted force error ``ef_c``) and before those of :mod:`.envelope`, in the
order of this module: :func:`gains_and_reference` (``M_s``, ``B_s``, ``qr'``, ``qr''``),
:func:`adaptive_damping` (``Phi``), :func:`integrate` (``qc'``, ``qc``). Pure numpy, no clock.
"""

from __future__ import annotations

import numpy as np

from .state import Cycle, ImpedanceState, LawConstants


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
