"""Variable impedance force tracking (paper section 3, eqs. 8-14) and the constant baseline.

Position-based impedance (admittance): the law turns the force error into a corrected position
command ``qc`` for the drive's position servo.  Units (our choice, documented): joint space,
``M`` [Nm s^2/rad], ``B`` [Nm s/rad] (the paper's M = 1.2, B = 45 taken as joint admittance),
forces as joint torques [Nm], stiffnesses in N/m at the link end, ``k = Kv L^2`` [Nm/rad].
Per joint, ``s = side`` (+1: surface in +q), measured force ``Fc = -s tau_ext_hat`` (observer),
force error ``ef = Fd - Fc``:

* free motion (paper eq. 12, ``ef = 0``), tracking the reference ``qd``:

      M (qc'' - qd'') + B (qc' - qd') + K_free (qc - qd) = 0

* contact, ``law='adaptive'`` (shipped): eq. 11 with ``K = 0`` (eq. 13) and the adaptive
  damping of Duan et al. 2018 (Jung, Hsia, Bonitz 2004; paper ref. [15]):

      M_s (qc'' - qr'') + B_s (qc' - qr' - s Phi) = s ef_c
      Phi(k) = Phi(k-1) + sigma ef_c(k-1) / B_s     (B_hat = B_s + dB with dB qc' = -B_s Phi)
      M_s = M k_hat / k_design,  B_s = B k_hat / k_design,  qr' = s Fd'(t + T_s) / k_hat
      ef_c = Fd(t + T_s) - [Fc + k_hat (qc - H x_link)]         (predicted force)

  ``k_hat``: online stiffness (``StiffnessEstimator``: RLS with forgetting on increments of
  force vs. link angle, both lagged by the observer model ``H``; prior ``Kv``).  ``Phi``: an
  integral of the force error in velocity units (steady error of a moving surface -> 0).
* contact, ``law='constant'`` (baseline, Jung-Hsia-Bonitz 2004 / Seraji-Colbaugh constant
  impedance with K = 0, same M, B): ``M (qc'' - qr'') + B (qc' - qr') = s ef`` with the
  reference ``qr = qe_hat + s Fd / Kv`` on the *nominal* ``Kv`` (with K = 0 only
  ``qr' = s Fd' / Kv`` matters, so a wrong ``Kv`` shows whenever Fd moves).

Why not the paper read literally (``schedule=False, lag_comp='none'``, the bench's
``literal``): with fixed M = 1.2, B = 45 the contact loop is an integrator of crossover
``w_c = k / B``: 2.8 rad/s on 2000 N/m (slow, a moving surface is lost) and 139 rad/s on
100000 N/m, three times the 44.7 rad/s observer bandwidth: unstable.  In the offline bench it
does no better than the baseline and worse on several scenarios (a 10000 N/m static contact
limit-cycles, RMS error of the paper 4.2 sine 0.078 vs 0.066 Nm).  The shipped law therefore
(1) scales M and B with the estimated stiffness, keeping ``w_c = k_design L^2 / B`` = 13.9
rad/s (the paper's gains exactly where its simulation used them, 10000 N/m) on every surface;
(2) compares the desired force with a *predicted* force: the observer's lag is undone with the
lag model (``obs_wn``, ``obs_zeta``: the paper's Ka = 2000 observer) on the link angle and the
servo's pending motion ``k (qc - x_link)`` is added, the desired force taken ``servo_delay``
ahead (a Smith predictor, which is what allows 13.9 rad/s behind a 44.7 rad/s observer);
(3) feeds ``Fd'`` forward through ``k_hat``.  The estimator learns only after an onset, after
a stiffness change (a force change without or against motion) and while Fd moves, so that a
surface moving under a constant force cannot drag the estimate.  ``Phi`` grows only near the
target in the contact phase (it unwinds always): it is for moving surfaces, not transients.

Phases, safety and bumpless switching: see :class:`ImpedanceController`; limits and
``check_params`` in ``impedance_safety``.

Stability condition relied on.  Contact loop with ideal servo and sensor, ``rho = k / k_hat``:
characteristic polynomial ``T M s^3 + T B s^2 + rho k_d T s + rho k_d sigma`` (k_d =
k_design L^2), Routh: ``0 <= sigma < T B / M`` for every ``rho > 0`` (M_s, B_s scale
together); explicit integration: ``T B / M < 1``.  With the observer and servo lags the
crossover ``rho k_design L^2 / B`` must stay below what the predictor tolerates: the design
value is checked against ``wc_max_ratio obs_wn`` (0.35 x 44.7 = 15.6 rad/s, the shipped
13.9 rad/s passes) and the offline plant with the estimator frozen is stable for
``k_hat >= k / 2`` (rho <= 2, 28 rad/s), oscillatory at rho = 3, unstable at rho = 5;
overestimates (rho < 1) only slow it down.  Hence the gains follow a stiffer estimate at
once and a softer one at most e-fold per ``k_fall_tau``, and the onset estimates (which read
low) count ``est_onset_bias`` = 2 times.  Should the estimate still read low (rho > 2: a
moving surface, a noisy onset), the loop oscillates; an oscillation of the force error faster
than 1.25 Hz (``OscillationDetector``: 4 half-cycles beyond ``osc_band``, each within
``osc_half_max``) multiplies the scheduled stiffness by ``osc_k_gain`` = 2.5, which is the
safe direction, until it stops.  Environment stiffness range: any, from ``k_min`` to
``k_max``, once the estimate is within that band.  The fixed-gain variants are checked on
``k_env_max``: stable only for ``k < wc_max_ratio obs_wn B / L^2`` (1.1e4 N/m).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from collab_joint_force.core.impedance_base import ImpedanceBase
from collab_joint_force.core.impedance_safety import (
    CLAMP_TRAVEL, PHASE_CONTACT, PHASE_FREE, PHASE_HOLD, PHASE_NAMES, ImpedanceConfig,
    ImpedanceStatus, check_params, clamp_output)

__all__ = ['ImpedanceConfig', 'ImpedanceController', 'ImpedanceStatus', 'check_params',
           'PHASE_NAMES']


class ImpedanceController(ImpedanceBase):
    """Per-joint admittance force controller, vectorized over ``n`` joints.

    ``step`` returns the position command for the servo and an :class:`ImpedanceStatus`.
    Phases per joint: free -> onset (observer contact flag: velocity zeroed, ``Fd`` ramped in
    from the predicted force) -> contact -> release (flag lost: bounded extra travel for
    ``release_timeout``) -> free; hold latches on a persistent ``|ef| > ef_max`` until
    :meth:`reset` (while the measured force exceeds ``Fd`` there, the command backs away from
    the surface at ``backoff_speed``, then stays).  Non-finite inputs hold that joint's
    output for the cycle.  A fast oscillation of the force error (``OscillationDetector``,
    ``osc_*``) multiplies the scheduled stiffness by ``osc_k_gain``: it means ``k_hat`` is low.

    ``ImpedanceController(cfg, n, link_length=0.25, side=+1)``; ``reset(q_now)``;
    ``set_config(cfg) -> list[str]`` (bumpless, rejected configurations change nothing);
    ``step(...) -> (q_cmd, status)``; ``k_env``: the stiffness estimate [N/m].
    """

    # ------------------------------------------------------------------ the cycle
    def step(self, dt: float, q_meas: Any, qd_meas: Any, tau_ext_hat: Any, contact_flag: Any,
             Fd: Any, q_ref: Any) -> tuple[np.ndarray, ImpedanceStatus]:
        """One control cycle: returns ``(q_cmd, status)``; every output is finite.

        ``q_meas``, ``qd_meas`` link angle [rad] and velocity [rad/s] (``qd_meas`` may be
        None; it is only checked for finiteness), ``tau_ext_hat`` observer estimate [Nm],
        ``contact_flag`` observer contact flag, ``Fd`` desired force magnitude [Nm] (>= 0),
        ``q_ref`` free-motion reference [rad].  Scalars broadcast to the ``n`` joints.
        A non-finite input holds that joint's last output; ``dt <= 0`` holds all.
        """
        c = self.cfg
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            dt = math.nan
        if not (dt > 0.0 and dt < math.inf):
            return self._hold_all('dt')
        dt = min(dt, c.dt_max)
        s = self.side
        sh = self._shape
        q, tau = np.asarray(q_meas, dtype=float), np.asarray(tau_ext_hat, dtype=float)
        fd, qr = np.asarray(Fd, dtype=float), np.asarray(q_ref, dtype=float)
        flag = np.asarray(contact_flag, dtype=bool)
        if q.shape != sh or tau.shape != sh or fd.shape != sh or qr.shape != sh \
                or flag.shape != sh:
            q, tau, fd, qr, flag = (np.broadcast_to(a, sh) for a in (q, tau, fd, qr, flag))
        total = q + tau + fd + qr
        if qd_meas is not None:
            total = total + self._vec(qd_meas)
        nbad = self.n - np.count_nonzero(np.isfinite(total))
        rejected: tuple[str, ...] = ()
        hold = self._hold
        if nbad:
            rejected = ('nonfinite',)
            bad = ~np.isfinite(total)
            hold = hold | bad
            q = np.where(bad, self.q_prev, q)
            tau = np.where(bad, self.tau_prev, tau)
            fd = np.where(bad, self.fd_prev, fd)
            qr = np.where(bad, self.qr_prev, qr)
        if not self._has_ref:
            self.qr_prev = qr
            self._has_ref = True
        self.q_prev, self.tau_prev = q, tau
        F = self._neg_side * tau
        xq = s * q
        fd = np.minimum(np.maximum(fd, 0.0), c.fd_max)

        # desired force: the rate-limited part passes, the excess (a step) is ramped in
        dfd = fd - self.fd_prev
        lim = c.fd_rate_max * dt
        dfd_ok = np.minimum(np.maximum(dfd, -lim), lim)
        d_pre = self.delta + (dfd - dfd_ok)
        delta = d_pre * math.exp(-dt / c.ramp_tau)

        # phases
        ph = self.phase
        if np.count_nonzero(flag ^ self._tracking):
            ph, delta, d_pre = self._transitions(ph, flag, hold, F, xq, fd, delta, d_pre)
        if self._counts[1]:   # release: back to free motion after release_timeout
            self.rel_timer = self.rel_timer + dt
            ph = np.where(self._rel & (self.rel_timer >= c.release_timeout), PHASE_FREE,
                          ph).astype(np.int8)
        if self._counts[2]:   # onset -> contact once the ramp is done
            ph = np.where(self._onset & (np.abs(delta) < 1e-3 + 0.01 * fd), PHASE_CONTACT,
                          ph).astype(np.int8)
        changed = None
        if ph is not self.phase:
            changed = ph != self.phase
            self._set_phase(ph)
            if not np.count_nonzero(changed):
                changed = None
        n_free, n_rel = self._counts[0], self._counts[1]
        free, tracking = self._free, self._tracking
        fd_eff = fd - delta

        # observer-lag model H: row 0 measured force (its yd: a filtered F'), row 1 link
        # angle (estimator input, lagged like the force), row 2 the same restarted at onset
        u = self._u
        u[0] = F
        u[1] = xq
        u[2] = xq
        y = self.lag.update(u, dt)

        # stiffness: learnt online, the gains follow a stiffer estimate at once and a softer
        # one at most e-fold per k_fall_tau
        self._est_dt += dt
        self._est_count += 1
        if self._est_count >= c.est_every:
            self._estimate(F, y[1], dfd_ok, dt, hold, nbad)
        k_est = self.est.k
        k_s = np.maximum(k_est, self.k_sched * math.exp(-dt / c.k_fall_tau))
        if self._est_holding:
            fresh = (self.est_hold > 0.0) & (self.est.samples > self.n_onset)
            k_s = np.where(fresh, c.est_onset_bias * k_est, k_s)
        self.k_sched = k_s

        # force errors: ef against the measured force; ef_c, the one the law integrates, adds
        # the force the observer has not shown yet and the servo will still add (predictor:
        # F + k (x_cmd - H x_link)), compared servo_delay ahead
        g = dfd_ok / dt
        ef = fd_eff - F
        if self.predict:
            ef_c = ef - k_s * (s * self.q_out - y[2]) + c.servo_delay * g
            g_ff = g + (c.servo_delay / dt) * (g - self.g_prev)
        else:
            ef_c, g_ff = ef, g
        self.g_prev = g
        if n_free:
            ef = ef * self._force_mask
            ef_c = ef_c * self._force_mask

        # an oscillating force error means the stiffness is underestimated: raise it (and
        # forget the estimator's data, which misled it)
        if self.scheduled and c.osc_k_gain > 1.0 and n_free < self.n:
            fired = self.osc.update(ef, dt)
            if fired is not None:
                k_s = np.where(fired, np.minimum(c.osc_k_gain * k_s, self.est.k_hi), k_s)
                self.est.restart(fired, k_s)
                self.k_sched = k_s
                self.osc_events = self.osc_events + fired

        # admittance gains and reference velocity (qr' = s Fd' / k, Jung's qr = qe + Fd / k)
        if self.scheduled:
            scale = k_s * self.inv_kd
            if n_free:
                scale = np.where(free, 1.0, scale)
            m_s, b_s = c.M * scale, c.B * scale
            vr = s * g_ff / k_s
        else:
            m_s, b_s = c.M, c.B
            vr = s * g_ff * (1.0 / self.kv_j)
        if n_free or n_rel:   # a reference faster than v_max is a step: no feedforward
            v_ref = (qr - self.qr_prev) / dt
            v_ref = v_ref * (np.abs(v_ref) <= c.v_max)
            vr = np.where(free, v_ref, vr * tracking)
        # consistent discretization: errors at the start of the step against the previous
        # reference, acceleration feedforward (qr'' dt = qr'(k) - qr'(k-1)): an admittance
        # on its reference stays exactly on it
        vr_prev, qr_prev = self.vr_prev, self.qr_prev
        if changed is not None:
            vr_prev = np.where(changed, vr, vr_prev)
        ar = (vr - vr_prev) / dt

        # adaptive damping (Duan et al. 2018): Phi(k) = Phi(k-1) + sigma ef(k-1) / B, grown
        # only near the target and in contact, unwound always (conditional integration)
        phi = self.phi
        if self.adaptive:
            efp = self.ef_prev
            near = np.abs(efp) < c.phi_band
            if np.count_nonzero(near) == self.n:
                grow = self._contact
            else:
                grow = self._contact & (near | (efp * phi * s < 0.0))
            if self._clamped:
                grow = grow & (self.clamp_prev == 0)
            phi = phi + grow * (c.sigma * efp / b_s)
            phi = np.minimum(np.maximum(phi, -c.phi_max), c.phi_max)
            if n_free:
                phi = phi * ~free
            sp = s * phi
        else:
            sp = 0.0

        # M_s (qc'' - qr'') + B_s (qc' - qr' - s Phi) + K (qc - qr) = s ef_c   (K only free)
        qc = self.q_out
        acc = ar + (s * ef_c) / m_s - self.b_over_m * (self.vc - vr_prev - sp)
        if n_free:
            acc = acc - (c.K_free * free) * (qc - qr_prev) / m_s
        vc = self.vc + acc * dt
        qc = qc + vc * dt

        # bounded extra travel: in contact and release the command stays within
        # release_travel beyond the last position with at least a quarter of the desired force
        # (the surface going away cannot make the command run off)
        firm = F >= 0.25 * fd_eff
        if n_free:
            firm = firm | free
        over = None
        if np.count_nonzero(firm) == self.n:   # the step limit is below release_travel
            self.rel_origin = self.q_out
        else:
            self.rel_origin = np.where(firm, self.q_out, self.rel_origin)
            bound = self.rel_origin + s * c.release_travel
            over = self._force_mask & (s * (qc - bound) > 0.0)
            if np.count_nonzero(over):
                qc = np.where(over, bound, qc)
                vc = np.where(over, (qc - self.q_out) / dt, vc)
            else:
                over = None

        # safety clamps, back-calculated into the admittance state (anti-windup)
        step = min(c.step_max, c.v_max * dt)
        outside = (np.abs(qc - self.q_out) > step) | (np.abs(qc - self.q_mid) > self.q_half)
        if np.count_nonzero(outside):
            q_out, v_out, flags = clamp_output(qc, vc, self.q_out, dt, self.q_min, self.q_max,
                                               c.v_max, c.step_max)
        else:
            q_out, v_out, flags = qc, vc, self._no_flags
        if over is not None:
            flags = flags | (CLAMP_TRAVEL * over)
        if self._counts[3] or nbad:
            q_out = np.where(hold, self.q_out, q_out)
            v_out = np.where(hold, 0.0, v_out)
            flags = flags * ~hold
            if self._counts[3]:
                # given up: back away from the surface at backoff_speed while the measured
                # force exceeds Fd, then hold (the command that gave up may be deep inside);
                # not blind: a joint whose input is bad this cycle stays
                back = self._hold & (F > fd)
                if nbad:
                    back = back & np.isfinite(total)
                if np.count_nonzero(back):
                    q_back = np.minimum(np.maximum(self.q_out - s * (c.backoff_speed * dt),
                                                   self.q_min), self.q_max)
                    q_out = np.where(back, q_back, q_out)
        self._clamped = bool(np.count_nonzero(flags))

        # give up (hold) on a persistent force error
        big = np.abs(ef) > c.ef_max
        if self._ef_timing or np.count_nonzero(big):
            self.ef_timer = (self.ef_timer + dt) * (big & tracking)
            self._ef_timing = bool(np.count_nonzero(self.ef_timer))
            gave = self.ef_timer > c.ef_max_time
            if np.count_nonzero(gave):
                self._set_phase(np.where(gave, PHASE_HOLD, self.phase).astype(np.int8))
                rejected = rejected + ('ef_max',)

        self.q_out, self.vc, self.phi = q_out, v_out, phi
        if changed is not None or n_free or n_rel:
            delta = delta * self._tracking
        self.delta = delta
        self.fd_prev, self.ef_prev, self.qr_prev, self.vr_prev = fd, ef_c, qr, vr
        self.clamp_prev = flags
        self.last_status = self._status(ef, ef_c, fd_eff, F, flags, hold, rejected)
        return q_out.copy(), self.last_status
