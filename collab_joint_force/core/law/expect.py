"""The law's expectation of the observer's estimate: what contact it means to make.

The observer cannot tell an intended contact from a collision: both are external torque. The
controller can, since it knows the force it asks for. Each cycle it states the external torque
it expects the observer to report, ``e``, the same sign as the estimate ``tau_ext_hat`` (the
surface's reaction: ``e = -s E`` for a force ``E >= 0`` on the surface side ``s``); the
observer's residual ``r - e`` (:mod:`collab_joint_force.core.observer.collision`) is then a
collision
only where the estimate leaves what the law intends.  Per joint, in force units:

* tracking (onset, contact) or held: the force the contact loop makes of the ramped desired
  force, ``P``: the rate-limited part of ``Fd`` is fed forward (``dFd_ok``, passed at once),
  the rest (the ramp ``delta`` of a step) closes through the loop at its crossover
  ``w_c = k_s / B_s`` (``k_design L^2 / B`` scheduled), then the observer-lag model ``H`` of
  the law (``obs_wn``, ``obs_zeta``: :class:`~.estimator.Lag2`):

      P(k) = P(k-1) + dFd_ok + (1 - exp(-w dt)) (Fd_eff - P(k-1) - dFd_ok)
      w = w_c, or FALL w_c where Fd_eff < P (the loop unloads slower: see FALL)
      E'' = obs_wn^2 (P - E) - 2 obs_zeta obs_wn E'

  so a step or a sine of ``Fd`` is expected as late as the loop makes it and the observer
  shows it; both restart at
  the onset from the measured force ``F = -s tau_ext_hat`` (clipped to ``[0, Fd]``, the touch
  the approach intended) and its rate ``F'`` (the lag model's row 0), as ``Fd_eff`` does
  (``contact_onset_and_loss``: ramped in from the force at onset).  Two things the law knows
  it cannot predict widen it, in the contact's direction only:

  - a first contact whose stiffness is not learnt yet (``est_open_time`` after the onset, not
    a re-contact): ``E = max(E, F)``, the force measured: the onset's transient on an unknown
    surface is not predictable (on 100000 N/m with Fd = 0.2 Nm the force overshoots to
    ~1.5 Nm), so no collision along the contact is flagged there, only one against it;
  - a surface seen moving in (the law's surface velocity ``v_e`` fed forward,
    ``surface_velocity``): ``E += k_s tau_h max(-v_e, 0)``, the force it adds over the law's
    prediction horizon ``tau_h`` (``force_errors``) before the correction lands;
* guarded approach (free motion, ``Fd > 0``) and release with ``Fd > 0``: contact is intended
  but its instant is not known: ``E = Fd``, a touch up to the desired force is expected (the
  collision rule is one-sided in contact: less than expected is no collision);
* free motion or release without a desired force: ``E = 0``, as today.

Without a lag model (``obs_wn = 0``) ``E = Fd_eff`` while tracking.  Pure numpy, no clock.
"""

from __future__ import annotations

import numpy as np

from .state import Cycle, ImpedanceState, LawConstants


#: where the force is to fall, the loop's crossover is taken this much slower: on the offline
#: plant a step of Fd from 2.9 down to 1.0 or 0.2 Nm on 10000 N/m unloads with ~0.2 s, not the
#: linear model's 72 ms behind the 50 ms ramp (servo delay, the unloading's motion), and an
#: expectation that falls faster than the force is a false collision (measured: 0.5 -> residual
#: peaks 0.11 / 0.16 Nm, 0.33 -> 0.043 / 0.066, 0.25 -> 0.037 / 0.054 Nm)
FALL = 0.25


def expected_torque(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The expectation stage (the module's equations): sets ``st.expected`` [Nm]."""
    run = st.tracking | st.in_hold
    nrun = np.count_nonzero(run)
    bound = (cy.fd > 0.0) & ~run
    if not nrun and not np.count_nonzero(bound):
        if np.count_nonzero(st.exp_run) or np.count_nonzero(st.expected):
            st.exp_run = run
            st.expected = np.zeros(p.n)
        return      # free motion without a desired force: nothing expected (the hot path)
    lag = st.exp_lag
    e_f = np.where(bound, cy.fd, 0.0)
    if nrun:
        start = run & ~st.exp_run
        if np.count_nonzero(start):
            F = cy.F
            fdot = st.lag.yd[0]
            lag.y = np.where(start, np.minimum(np.maximum(F, 0.0), cy.fd), lag.y)
            lag.yd = np.where(start, np.where(F < cy.fd, np.maximum(fdot, 0.0), 0.0), lag.yd)
            st.exp_force = np.where(start, lag.y, st.exp_force)
        pf = st.exp_force + cy.dfd_ok
        w_c = cy.k_s / cy.b_s
        # unloading is expected at FALL times the crossover: the one-sided rule only minds an
        # expectation below the force, and the loop unloads slower than its linear model
        w_c = np.where(cy.fd_eff < pf, FALL * w_c, w_c)
        pf = np.where(run, pf + -np.expm1(-dt * w_c) * (cy.fd_eff - pf), pf)
        st.exp_force = pf
        if p.cfg.obs_wn > 0.0:
            y = lag.update(np.where(run, pf, lag.y), dt)
        else:
            y = pf
        learning = st.tracking & ~st.learnt & ~st.recontact
        if np.count_nonzero(learning):
            # a first contact, its stiffness not learnt yet: the law's transient is not
            # predictable (an onset on a stiff surface overshoots): the force measured is
            y = np.where(learning, np.maximum(y, cy.F), y)
        if cy.ve is not None and p.predict:
            # a surface seen moving in: what it adds before the law's correction lands
            tau_h = p.lead + p.cfg.servo_delay + 0.125 / p.cfg.obs_wn + p.cfg.ve_tau
            y = y + (cy.k_s * tau_h) * np.maximum(-cy.ve, 0.0)
        e_f = np.where(run, y, e_f)
    st.exp_run = run
    st.expected = p.neg_side * e_f
