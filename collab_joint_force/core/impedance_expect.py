"""The law's expectation of the observer's estimate: what contact it means to make.

The observer cannot tell an intended contact from a collision: both are external torque. The
controller can, since it knows the force it asks for. Each cycle it states the external torque
it expects the observer to report, ``e``, the same sign as the estimate ``tau_ext_hat`` (the
surface's reaction: ``e = -s E`` for a force ``E >= 0`` on the surface side ``s``); the
observer's residual ``r - e`` (:mod:`collab_joint_force.core.collision`) is then a collision
only where the estimate leaves what the law intends.  Per joint, in force units:

* tracking (onset, contact) or held: the ramped desired force through the observer-lag model
  ``H`` of the law (``obs_wn``, ``obs_zeta``: :class:`~.impedance_estimator.Lag2`),

      E'' = obs_wn^2 (Fd_eff - E) - 2 obs_zeta obs_wn E'

  so a step or a sine of ``Fd`` is expected as late as the observer shows it; it restarts at
  the onset from the measured force ``F = -s tau_ext_hat`` (clipped to ``[0, Fd]``, the touch
  the approach intended) and its rate ``F'`` (the lag model's row 0), as ``Fd_eff`` does
  (``contact_onset_and_loss``: ramped in from the force at onset);
* guarded approach (free motion, ``Fd > 0``) and release with ``Fd > 0``: contact is intended
  but its instant is not known: ``E = Fd``, a touch up to the desired force is expected (the
  collision rule is one-sided in contact: less than expected is no collision);
* free motion or release without a desired force: ``E = 0``, as today.

Without a lag model (``obs_wn = 0``) ``E = Fd_eff`` while tracking.  Pure numpy, no clock.
"""

from __future__ import annotations

import numpy as np

from collab_joint_force.core.impedance_state import Cycle, ImpedanceState, LawConstants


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
        if p.cfg.obs_wn > 0.0:
            y = lag.update(np.where(run, cy.fd_eff, lag.y), dt)
        else:
            y = cy.fd_eff
        e_f = np.where(run, y, e_f)
    st.exp_run = run
    st.expected = p.neg_side * e_f
