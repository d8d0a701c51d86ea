"""The law's cycle, first half: inputs, Fd ramp, phases, lag model, stiffness, force errors.

Each stage is a function of the constants ``p`` (:class:`LawConstants`), the state ``st``
(:class:`ImpedanceState`, updated in place) and the cycle record ``cy`` (:class:`Cycle`);
``ImpedanceController.step`` (:mod:`.controller`, where the law is derived) calls them in the
order of this module (:data:`~.controller.STAGES`), then those of :mod:`.admittance` and
:mod:`.envelope`.  Symbols: ``s`` the side, ``F`` the measured force ``Fc = -s tau_ext_hat``,
``k_hat`` the stiffness estimate, ``H`` the observer lag model.  Pure numpy, no clock.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .status import PHASE_CONTACT, PHASE_FREE, PHASE_ONSET, PHASE_RELEASE
from .state import Cycle, ImpedanceState, LawConstants


#: a guarded reference is limited only when it runs ahead of the limit by more than this [rad]
GUARD_TOL = 1e-12
#: time constant of the surface velocity's noise estimate [s]
VE_NOISE_TAU = 0.5


def vec(x: Any, n: int) -> np.ndarray:
    """``x`` as a float array of shape ``(n,)`` (broadcast, not copied)."""
    a = np.asarray(x, dtype=float)
    return a if a.shape == (n,) else np.broadcast_to(a, (n,))


def read_inputs(p: LawConstants, st: ImpedanceState, q_meas: Any, qd_meas: Any,
                tau_ext_hat: Any, contact_flag: Any, Fd: Any, q_ref: Any) -> Cycle:
    """Broadcast the inputs to ``(n,)``; a joint with a non-finite input is held this cycle
    on its previous inputs (``hold``, ``rejected = ('nonfinite',)``).

    ``F = -s tau_ext_hat``, ``xq = s q``, ``fd`` clamped to ``[0, fd_max]``; ``q``, ``tau``
    become the state's previous inputs; the first reference seen is also the previous one
    (no reference velocity on the first cycle), or the command where the first reference
    lies more than ``step_max`` ahead of it toward the surface: a step, which a guarded
    approach takes from where the joint is.
    """
    c, sh = p.cfg, p.shape
    cy = Cycle()
    q, tau = np.asarray(q_meas, dtype=float), np.asarray(tau_ext_hat, dtype=float)
    fd, qr = np.asarray(Fd, dtype=float), np.asarray(q_ref, dtype=float)
    flag = np.asarray(contact_flag, dtype=bool)
    if q.shape != sh or tau.shape != sh or fd.shape != sh or qr.shape != sh \
            or flag.shape != sh:
        q, tau, fd, qr, flag = (np.broadcast_to(a, sh) for a in (q, tau, fd, qr, flag))
    total = q + tau + fd + qr
    if qd_meas is not None:
        total = total + vec(qd_meas, p.n)
    nbad = p.n - np.count_nonzero(np.isfinite(total))
    rejected: tuple[str, ...] = ()
    hold = st.in_hold
    if nbad:
        rejected = ('nonfinite',)
        bad = ~np.isfinite(total)
        hold = hold | bad
        q = np.where(bad, st.q_prev, q)
        tau = np.where(bad, st.tau_prev, tau)
        fd = np.where(bad, st.fd_prev, fd)
        qr = np.where(bad, st.qr_prev, qr)
    fd = np.minimum(np.maximum(fd, 0.0), c.fd_max)
    if not st.has_ref:
        # a first reference more than a step ahead of the command is a step from it (so a
        # guarded approach starts where the joint is), else the reference's own start
        ahead = p.side * (qr - st.q_out) > c.step_max
        st.qr_prev = np.where(ahead, st.q_out, qr)
        st.has_ref = True
    st.q_prev, st.tau_prev = q, tau
    cy.q, cy.tau, cy.qr, cy.flag, cy.total = q, tau, qr, flag, total
    cy.nbad, cy.hold, cy.rejected = nbad, hold, rejected
    cy.F = p.neg_side * tau
    cy.xq = p.side * q
    cy.fd = fd
    return cy


def fd_ramp(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Desired force: the rate-limited part passes, the excess (a step) is ramped in.

        dFd_ok = clip(Fd(k) - Fd(k-1), +-fd_rate_max dt)
        d_pre = delta(k-1) + (dFd - dFd_ok),   delta(k) = d_pre exp(-dt / ramp_tau)

    and the law tracks ``Fd_eff = Fd - delta`` (``phases``).
    """
    c = p.cfg
    dfd = cy.fd - st.fd_prev
    lim = c.fd_rate_max * dt
    cy.dfd_ok = np.minimum(np.maximum(dfd, -lim), lim)
    d_pre = st.delta + (dfd - cy.dfd_ok)
    cy.delta = d_pre * math.exp(-dt / c.ramp_tau)


def contact_onset_and_loss(p: LawConstants, st: ImpedanceState, cy: Cycle,
                           ph: np.ndarray) -> np.ndarray:
    """Contact onset (bumpless, ramped ``Fd``) and loss (-> release), per joint; returns the
    new phase array (``ph`` itself when nothing changed).

    Onset (flag set, not tracking, not held): the predictor's row of ``H`` restarts
    consistent with the measured force, which is still catching up at rate ``F'``:
    ``y = x - lead F' / k``, ``y' = F' / k``; ``Fd`` is ramped in from the force predicted at
    onset, ``delta = Fd - clip(F + k (s qc - y), 0, Fd)`` (so ``ef_c`` starts near 0);
    ``vc = 0`` (``onset_stop``), ``Phi = 0``, the estimator's windows open.  Loss (flag
    cleared while tracking): release, its timer at 0.
    """
    c, lag = p.cfg, st.lag
    start = cy.flag & ~st.tracking & ~cy.hold
    lost = ~cy.flag & st.tracking & ~cy.hold
    if np.count_nonzero(start):
        fdot = lag.yd[0]
        kk = st.k_sched
        lag.y[2] = np.where(start, cy.xq - p.lead * fdot / kk, lag.y[2])
        lag.yd[2] = np.where(start, fdot / kk, lag.yd[2])
        F = cy.F
        f_pred = F + kk * (p.side * st.q_out - lag.y[2]) if p.predict else F
        f0 = np.minimum(np.maximum(f_pred, 0.0), cy.fd)
        cy.delta = np.where(start, cy.fd - f0, cy.delta)
        if c.onset_stop:
            st.vc = np.where(start, 0.0, st.vc)
        st.phi = np.where(start, 0.0, st.phi)
        st.est_hold = np.where(start, c.est_holdoff, st.est_hold)
        st.est_open = np.where(start, c.est_open_time, st.est_open)
        st.n_onset = np.where(start, st.est.samples, st.n_onset)
        st.k_onset = np.where(start, st.k_sched, st.k_onset)
        st.since_onset = np.where(start, 0.0, st.since_onset)
        st.recontact = np.where(start, st.learnt, st.recontact)
        st.est_holding = c.est_holdoff > 0.0
        ph = np.where(start, PHASE_ONSET, ph).astype(np.int8)
    if np.count_nonzero(lost):
        ph = np.where(lost, PHASE_RELEASE, ph).astype(np.int8)
        st.rel_timer = np.where(lost, 0.0, st.rel_timer)
    return ph


def phases(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Phase transitions: onset / loss (:func:`contact_onset_and_loss`), release -> free after
    ``release_timeout``, onset -> contact once the ramp is done (``|delta| < 1e-3 + 0.01 Fd``).

    Sets ``changed``, ``n_free``, ``n_rel`` and ``Fd_eff = Fd - delta``.
    """
    c = p.cfg
    ph = st.phase
    if np.count_nonzero(cy.flag ^ st.tracking):
        ph = contact_onset_and_loss(p, st, cy, ph)
    if st.counts[1]:   # release: back to free motion after release_timeout
        st.rel_timer = st.rel_timer + dt
        ph = np.where(st.in_release & (st.rel_timer >= c.release_timeout), PHASE_FREE,
                      ph).astype(np.int8)
    if st.counts[2]:   # onset -> contact once the ramp is done
        ph = np.where(st.in_onset & (np.abs(cy.delta) < 1e-3 + 0.01 * cy.fd), PHASE_CONTACT,
                      ph).astype(np.int8)
    changed = None
    if ph is not st.phase:
        changed = ph != st.phase
        st.set_phase(ph)
        if not np.count_nonzero(changed):
            changed = None
    cy.changed = changed
    cy.n_free, cy.n_rel = st.counts[0], st.counts[1]
    cy.fd_eff = cy.fd - cy.delta


def guarded_approach(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """A guarded approach: a joint in free motion with a desired force set (``Fd > 0``, no
    contact flagged) has its reference move toward the surface (``+s``) at most at
    ``approach_speed`` from the previous one, ``s qr <= s qr(k-1) + approach_speed dt``
    (away from the surface: unlimited), so a step of the reference makes contact gently;
    ``st.approach`` the limit in force per joint (0 elsewhere)."""
    guard = st.in_free & (cy.fd > 0.0) if cy.n_free else None
    if guard is None or not np.count_nonzero(guard):
        if st.guarding:
            st.guarding = False
            st.approach = np.zeros(p.n)
        return
    st.guarding = True
    v = p.cfg.approach_speed
    st.approach = np.where(guard, v, 0.0)
    s = p.side
    lim = st.qr_prev + s * (v * dt)
    # (a reference moving at exactly approach_speed passes untouched, rounding aside)
    cy.qr = np.where(guard & (s * (cy.qr - lim) > GUARD_TOL), lim, cy.qr)


def lag_model(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Observer-lag model ``H`` (``Lag2``, ``obs_wn``, ``obs_zeta``): row 0 the measured force
    (its ``yd``: a filtered ``F'``), row 1 the link angle (estimator input, lagged like the
    force), row 2 the same restarted at onset (the predictor's ``H x_link``), row 3 row 1
    (one cycle old) filtered like row 0, so that its ``yd`` and row 0's match in lag."""
    u = st.u
    u[0] = cy.F
    u[1] = cy.xq
    u[2] = cy.xq
    u[3] = st.lag.y[1]
    cy.y = st.lag.update(u, dt)


def estimator_update(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Stiffness estimator update (every ``est_every`` cycles) and its learning windows.

    The estimate learns for ``est_open_time`` after an onset, after a stiffness change
    (force change without motion) and while ``Fd`` moves (``|dFd_ok| > est_fd_rate dt``);
    otherwise it is frozen, so a surface moving under a constant force cannot drag it.  The
    observer's lag around the touch is nonlinear (the pre-touch motion is in the lagged
    position): estimates of the first ``est_holdoff`` seconds read low, count
    ``est_onset_bias`` times (:func:`stiffness_schedule`) and are then forgotten.  Only
    tracking joints with ``F > est_f_gate`` and good input are active.  After a re-contact
    (the estimator learnt in an earlier contact) the estimate stays within a factor
    ``est_recontact`` of the stiffness scheduled at that onset: a surface coming back at
    the joint reads stiff (``dF = k (dx - dx_e)``, ``dx`` small), and an overestimate by 10
    slows the loop tenfold while the surface presses in.  A moving ``Fd`` opens no window
    where the surface is seen moving (a surface velocity fed forward last cycle): ``dF = k
    (dx - dx_e)`` with ``dx_e`` unknown biases every increment, and with the velocity fed
    forward the loop does not need a better estimate than the one it has (onsets and
    stiffness breaks still open it).
    """
    c, e = p.cfg, st.est
    edt = st.est_dt
    act = st.tracking & (cy.F > c.est_f_gate)
    if cy.nbad:
        act = act & ~cy.hold
    # a moving Fd opens the window only on a surface not seen moving (ve fed forward last
    # cycle): there dF = k (dx - dx_e) with dx_e unknown biases every increment
    fd_moves = (np.abs(cy.dfd_ok) > c.est_fd_rate * dt) & (st.ve_used == 0.0)
    st.est_open = np.where(fd_moves, c.est_open_time, st.est_open - edt)
    e.update(cy.y[1], cy.F, act, edt, st.est_open > 0.0)
    known = st.recontact & (st.since_onset <= c.est_open_time)
    if np.count_nonzero(known):
        # a re-contact: the surface was learnt before it; an onset on a surface moving in
        # reads many times stiffer (the force rises with no motion of the joint), so its
        # estimate stays within est_recontact of what was learnt
        r = c.est_recontact
        e.k = np.where(known, np.minimum(np.maximum(e.k, st.k_onset / r), st.k_onset * r),
                       e.k)
    if e.brk is not None:
        st.est_open = np.where(e.brk, c.est_open_time, st.est_open)
    if st.est_holding:
        st.est_hold = st.est_hold - edt
        ended = (st.est_hold <= 0.0) & (st.est_hold > -edt)
        if np.count_nonzero(ended):
            e.restart(ended, e.k)
        st.est_holding = bool(np.count_nonzero(st.est_hold > 0.0))
    st.est_dt, st.est_count = 0.0, 0


def stiffness_schedule(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The stiffness the gains use: learnt online (:func:`estimator_update`); the schedule
    follows a stiffer estimate at once and a softer one at most e-fold per ``k_fall_tau``:

        k_s(k) = max(k_hat, k_s(k-1) exp(-dt / k_fall_tau))

    and during the onset hold-off, once the estimator has a fresh sample,
    ``k_s = est_onset_bias k_hat`` (the onset estimates read low).
    """
    c = p.cfg
    st.est_dt += dt
    st.est_count += 1
    if st.est_count >= c.est_every:
        estimator_update(p, st, cy, dt)
    k_est = st.est.k
    k_s = np.maximum(k_est, st.k_sched * math.exp(-dt / c.k_fall_tau))
    if st.est_holding:
        fresh = (st.est_hold > 0.0) & (st.est.samples > st.n_onset)
        k_s = np.where(fresh, c.est_onset_bias * k_est, k_s)
    st.k_sched = cy.k_s = k_s


def surface_velocity(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The surface's velocity in contact (x = s q coordinates), from the spring law
    ``F = k (x - x_e)``: ``x_e' = x' - F' / k``, on the lag model's matched derivatives

        ve_raw = (H4 H x)' - (H4 F_obs)' / k_s,    ve' = (ve_raw - ve) / ve_tau

    its rate limited to ``ve_acc`` (a surface accelerates smoothly; a stiffness step, which
    also moves ``F``, does not pass as motion) and a dead band of ``ve_dead`` plus
    ``ve_noise_k`` times the estimate's own noise (its input's variance about it, over
    ``VE_NOISE_TAU``, scaled by the filter's ``a / (2 - a)``) removed: a still surface
    reads still, whatever the torque sensor's noise.  0 outside contact, and for
    ``est_open_time`` after the first onset (the stiffness is still being learnt from the
    prior there: with ``rho`` far from 1 the estimate would be the joint's own motion, fed
    back); from a later onset on, on the stiffness learnt in the earlier contact, it is on at
    once (a surface coming back).
    ``ve_ff`` scales it (0: off, ``cy.ve = None``).  With ``k_s = k / rho`` this is ``(1 -
    rho) H x' + rho H x_e'``: fed forward (:func:`force_errors`, ``gains_and_reference``)
    it makes the contact loop's crossover ``k_s / B_s = k_design L^2 / B`` whatever the
    estimate's error rho (ideal servo and sensor), and a moving surface is followed instead
    of being corrected after the fact.
    """
    c = p.cfg
    if cy.n_free == p.n or c.ve_ff <= 0.0 or not p.scheduled:
        # every joint free (the approach, the hot path of free motion), or switched off:
        # nothing is fed forward and nothing to estimate (the timers count contact time)
        cy.ve = None
        if np.count_nonzero(st.ve_used):
            st.ve, st.ve_var, st.ve_used = np.zeros(p.n), np.zeros(p.n), np.zeros(p.n)
        if cy.n_free == p.n:
            return
    st.since_onset = st.since_onset + dt
    settled = st.in_contact & (st.since_onset > c.est_open_time)
    st.learnt = st.learnt | settled
    if c.ve_ff <= 0.0 or not p.scheduled:
        return
    lag = st.lag
    raw = lag.yd[3] - lag.yd[0] / cy.k_s
    a = dt / (c.ve_tau + dt)
    # it acts once settled, or at once on a re-contact (a stiffness learnt before); its
    # noise is measured through the whole contact, so it starts with a wide dead band
    act = settled | (st.tracking & st.recontact)
    dev = raw - st.ve
    lim = c.ve_acc * dt
    st.ve = np.where(act, st.ve + np.minimum(np.maximum(a * dev, -lim), lim), 0.0)
    b = dt / (VE_NOISE_TAU + dt)
    st.ve_var = np.where(st.tracking, st.ve_var + b * (dev * dev - st.ve_var), 0.0)
    dead = c.ve_dead + c.ve_noise_k * np.sqrt(st.ve_var * (a / (2.0 - a)))
    cy.ve = np.sign(st.ve) * np.maximum(np.abs(st.ve) - dead, 0.0) * c.ve_ff
    st.ve_used = cy.ve


def force_errors(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """Force errors: ``ef = Fd_eff - Fc`` against the measured force; ``ef_c``, the one the
    law integrates, adds the force the observer has not shown yet and the servo will still
    add (a Smith predictor, ``F + k (x_cmd - H x_link)``), compared ``servo_delay`` (T_s)
    ahead (``lag_comp='predict'``):

        ef_c = ef - k_s (s qc - H x_link) + T_s g,     g = dFd_ok / dt
        g_ff = g + (T_s / dt) (g(k) - g(k-1))          (Fd'(t + T_s), the feedforward)

    else ``ef_c = ef``, ``g_ff = g``.  Both errors are 0 in free motion.  With a surface
    velocity ``ve`` (:func:`surface_velocity`) the surface is predicted where it will be
    when the command takes effect, ``tau_h = lead + T_s + 1 / (8 obs_wn) + ve_tau`` (the lag
    model's, the servo's and the estimate's delays) ahead: ``ef_c += k_s tau_h ve``.
    """
    c = p.cfg
    g = cy.dfd_ok / dt
    ef = cy.fd_eff - cy.F
    if p.predict:
        ef_c = ef - cy.k_s * (p.side * st.q_out - cy.y[2]) + c.servo_delay * g
        g_ff = g + (c.servo_delay / dt) * (g - st.g_prev)
        if cy.ve is not None:
            tau_h = p.lead + c.servo_delay + 0.125 / c.obs_wn + c.ve_tau
            ef_c = ef_c + (cy.k_s * tau_h) * cy.ve
    else:
        ef_c, g_ff = ef, g
    st.g_prev = g
    if cy.n_free:
        ef = ef * st.force_mask
        ef_c = ef_c * st.force_mask
    cy.ef, cy.ef_c, cy.g_ff = ef, ef_c, g_ff


def oscillation_guard(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """An oscillating force error (``OscillationDetector`` on ``ef``) means the stiffness is
    underestimated: ``k_s <- min(osc_k_gain k_s, k_max)`` and the estimator's data, which
    misled it, is forgotten (scheduled law, ``osc_k_gain > 1``, some joint not free)."""
    c = p.cfg
    if p.scheduled and c.osc_k_gain > 1.0 and cy.n_free < p.n:
        fired = st.osc.update(cy.ef, dt)
        if fired is not None:
            k_s = np.where(fired, np.minimum(c.osc_k_gain * cy.k_s, st.est.k_hi), cy.k_s)
            st.est.restart(fired, k_s)
            st.k_sched = cy.k_s = k_s
            st.osc_events = st.osc_events + fired
