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
    ~1.5 Nm), so no collision along the contact is flagged there, only one against it.
    When the window closes the model restarts from the force measured then (``P = E = F``,
    ``E'`` the measured rate), not from its own course: on a surface already moving in at the
    first contact the force stands above ``Fd`` then, and the step down to the nominal
    expectation was the sweep's false collision (10000 N/m moving 0.3 deg at 0.3 Hz from
    t = 0: 0.27 Nm of residual at the window's end);
  - a surface seen moving in (the law's surface velocity ``v_e`` fed forward,
    ``surface_velocity``): ``M = k_s tau_h max(-v_e, 0)``, the force it adds over the law's
    prediction horizon ``tau_h`` (``force_errors``) before the correction lands, part of the
    band below;
* release without a desired force (the contact flag fell while the expectation ran): the
  same model unloads to 0 (``Fd_eff = 0``, at ``FALL w_c``): the flag falls with ~0.1 Nm
  still on and the loop takes ~0.3 s to unload 2.9 Nm; an expectation dropped to 0 there was
  the soak's release false collision (issue 24);
* the band ``U`` (:func:`model_band`, the expectation's own uncertainty, added along the
  contact): where the law's model of the contact loop has shown itself wrong, the force
  falling short of what was expected of it (a stiffness it has wrong, a surface giving way,
  the loop's response to an Fd step), a bounce past the expectation by as much may follow
  within ``BAND_TAU``; a surface seen moving in adds the force it brings before the
  correction lands, held the same way (the law may reinterpret it as stiffness, ``v_e``
  gone, faster than the force changes).  A push shows as *more* force first: it does not
  widen the band, which is the push's signature (detected within ~20 ms, 1 Nm on 2.9).
  An explicit surface estimate's uncertainty (:class:`EnvUncertainty`, the law issue's
  environment estimator) widens it further when a stage provides it;
* guarded approach (free motion, ``Fd > 0``) and release with ``Fd > 0``: contact is intended
  but its instant is not known: ``E = Fd``, a touch up to the desired force is expected (the
  collision rule is one-sided in contact: less than expected is no collision);
* free motion or release without a desired force: ``E = 0``, as today.

Without a lag model (``obs_wn = 0``) ``E = Fd_eff`` while tracking.  Pure numpy, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from .state import Cycle, ImpedanceState, LawConstants


#: where the force is to fall, the loop's crossover is taken this much slower: on the offline
#: plant a step of Fd from 2.9 down to 1.0 or 0.2 Nm on 10000 N/m unloads with ~0.2 s, not the
#: linear model's 72 ms behind the 50 ms ramp (servo delay, the unloading's motion), and an
#: expectation that falls faster than the force is a false collision (measured: 0.5 -> residual
#: peaks 0.11 / 0.16 Nm, 0.33 -> 0.043 / 0.066, 0.25 -> 0.037 / 0.054 Nm)
FALL = 0.25
#: the band (:func:`model_band`): a model error the loop has shown is held this long [s] ...
BAND_TAU = 0.3
#: ... as this share of it, the other way: a loop whose force fell short of its model by x
#: (a stiffness it has wrong, a surface that gave way) may bounce back past it by as much
BAND_GAIN = 1.0
#: the standard deviations of an explicit surface estimate the band allows (EnvUncertainty)
ENV_SIGMAS = 3.0


@dataclass(frozen=True)
class EnvUncertainty:
    """The seam for an explicit surface estimate's uncertainty (the environment estimator of
    the law issue, per joint, joint units): ``k_rel_std`` the stiffness's relative standard
    deviation [-], ``ve_std`` the surface velocity's [rad/s], ``qe_std`` the surface
    position's [rad].  A stage that has them sets ``ImpedanceState.env_uncertainty``;
    :func:`model_band` widens the band by them (``ENV_SIGMAS`` standard deviations).  Absent
    (today), the band is the shown model error alone."""

    k_rel_std: np.ndarray
    ve_std: np.ndarray
    qe_std: np.ndarray


def model_band(p: LawConstants, st: ImpedanceState, cy: Cycle, y: np.ndarray,
               run: np.ndarray, dt: float, moving: Optional[np.ndarray] = None,
               env: Optional[EnvUncertainty] = None) -> np.ndarray:
    """The expectation's own uncertainty along the contact, ``U >= 0`` [Nm] (module
    docstring): the model error the contact loop has shown, held and decaying,

        U(k) = max(U(k-1) exp(-dt / BAND_TAU), BAND_GAIN max(E(k-1) - F(k), 0), M(k))

    (``E(k-1)`` the nominal expectation of this estimate, ``F(k)`` the force it shows, ``M``
    the force a surface seen moving in adds, ``moving``: it is held like the rest, so that
    the law reinterpreting that force as stiffness, ``k_s`` jumping and ``v_e`` gone, does
    not drop the expectation faster than the force: the sweep's 3000 -> 30000 N/m ramp)

    plus, given an explicit surface estimate's uncertainty (``env``),
    ``ENV_SIGMAS (k_rel_std |k_s (s q_out - H x)| + k_s (tau_h ve_std + qe_std))``: the force
    the commands still in flight make on an uncertain stiffness, and the surface's own
    position and motion over the prediction horizon.  0 where the expectation does not run."""
    if st.exp_band is None:
        st.exp_band = np.vstack((np.zeros(p.n), y))
    prev, e_prev = st.exp_band
    # the estimate against what was expected of it (last cycle's nominal expectation)
    shown = np.where(run & st.exp_run, np.maximum(e_prev - cy.F, 0.0), 0.0)
    u = np.maximum(prev * math.exp(-dt / BAND_TAU), BAND_GAIN * np.nan_to_num(shown))
    if moving is not None:
        u = np.maximum(u, moving)
    u = np.where(run, u, 0.0)
    st.exp_band = np.vstack((u, y))
    if env is None:
        return u
    flight = np.abs(cy.k_s * (p.side * st.q_out - cy.y[2])) if p.predict else 0.0
    tau_h = p.lead + p.cfg.servo_delay + 0.125 / p.cfg.obs_wn + p.cfg.ve_tau
    extra = ENV_SIGMAS * (env.k_rel_std * flight + cy.k_s * (tau_h * env.ve_std + env.qe_std))
    return u + np.where(run, np.nan_to_num(extra), 0.0)


def expected_torque(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The expectation stage (the module's equations): sets ``st.expected`` [Nm]."""
    # a release without a desired force unloads through the same model (to 0) as long as
    # the expectation ran into it: the force does not vanish with the contact flag
    unload = st.in_release & st.exp_run & (cy.fd <= 0.0)
    run = st.tracking | st.in_hold | unload
    nrun = np.count_nonzero(run)
    bound = (cy.fd > 0.0) & ~run
    if not nrun and not np.count_nonzero(bound):
        if np.count_nonzero(st.exp_run) or np.count_nonzero(st.expected):
            st.exp_run = run
            st.expected = np.zeros(p.n)
            st.exp_band = None
            st.exp_open = None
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
        learning = st.tracking & ~st.learnt & ~st.recontact
        if st.exp_open is not None:
            handover = run & st.exp_open & ~learning
            if np.count_nonzero(handover):
                # the stiffness is learnt: the model takes over from the force measured
                # (where the open window left it, e.g. above Fd on a surface moving in),
                # not from its own nominal course: no step down of the expectation
                F = np.maximum(cy.F, 0.0)
                lag.y = np.where(handover, F, lag.y)
                lag.yd = np.where(handover, st.lag.yd[0], lag.yd)
                st.exp_force = np.where(handover, F, st.exp_force)
        st.exp_open = learning
        pf = st.exp_force + np.where(unload, 0.0, cy.dfd_ok)
        target = np.where(unload, 0.0, cy.fd_eff)
        w_c = cy.k_s / cy.b_s
        # unloading is expected at FALL times the crossover: the one-sided rule only minds an
        # expectation below the force, and the loop unloads slower than its linear model
        w_c = np.where(target < pf, FALL * w_c, w_c)
        pf = np.where(run, pf + -np.expm1(-dt * w_c) * (target - pf), pf)
        st.exp_force = pf
        if p.cfg.obs_wn > 0.0:
            y = lag.update(np.where(run, pf, lag.y), dt)
        else:
            y = pf
        moving = None
        if cy.ve is not None and p.predict:
            # a surface seen moving in: what it adds before the law's correction lands
            tau_h = p.lead + p.cfg.servo_delay + 0.125 / p.cfg.obs_wn + p.cfg.ve_tau
            moving = (cy.k_s * tau_h) * np.maximum(-cy.ve, 0.0)
        y = y + model_band(p, st, cy, y, run, dt, moving,
                           st.env_uncertainty)
        if np.count_nonzero(learning):
            # a first contact, its stiffness not learnt yet: the law's transient is not
            # predictable (an onset on a stiff surface overshoots): the force measured is
            y = np.where(learning, np.maximum(y, cy.F), y)
        e_f = np.where(run, y, e_f)
    st.exp_run = run
    st.expected = p.neg_side * e_f
