"""The law's stages on the explicit surface estimate (issue 23): estimate, then command.

:func:`surface_estimate` runs the EKF of :mod:`.environment` on the time-aligned pair (the
link angle and the complementary force from the joint torque, or the observer's force and
the link angle through its lag model; an estimate starts when the pair's force exceeds
:data:`START_GATE` ``env_f_gate``, before the observer's contact flag, and also yields the
diagnostic ``beyond``: :func:`.environment.beyond` over the admittance's horizon, or the force
lost while pressing a surface estimated moving), and :func:`surface_command` replaces the
admittance's command, where the estimate is in hand and ``env_command`` is on, by the command
from the predicted surface (a Smith predictor on the surface):

    x_c(t) = x_e(t - d | t - d) predicted over tau = d + T_s + T,  + (Fd_eff + T_s Fd' + u) / k_hat
    u' = env_ki ef                                       (the remaining force error, Nm)
    q_c = s x_c

``d`` the pair's delay (0 with the joint torque, ``2 zeta / obs_wn`` without), ``T_s`` the
servo's delay (``servo_delay``), ``T`` the period (the command is held one period); the
command moves at most ``env_slew`` relative to the predicted surface, ``|x_c' - x_e'| <=
env_slew`` (the joint torque's fast part carries the link's inertia ``J q''``, which the
complementary force does not remove: a jerk of the command feeds back through the estimate;
test/test_law_environment.py shows a sweep cell that loses its contact without it).  With the
pair's force ``F = k (x - x_e)`` the surface estimate is ``x - F / k_hat = (1 - rho) x + rho
x_e`` (``rho = k / k_hat``): the command is exact at DC for any ``k_hat`` (``F = Fd``), and
the loop through the estimate has gain ``1 - rho``, stable for ``k_hat > k / 2`` (the gate
``std(ln k) < env_k_gate`` keeps the admittance in charge until then: the onset).  The switch
is blended in over ``env_blend`` so the command stays continuous.

Re-contact at the surface's pace: after a contact loss, while the estimate is recent (its
last update less than ``env_memory`` ago) and ``Fd > 0``, the command follows the predicted
surface with an offset ``c`` that closes toward it at ``approach_speed`` *relative to the
surface* (``c' = approach_speed``, ``c <= Fd / k_hat``), so a receding surface is followed at
its own speed (bounded by ``v_max`` and the position limits in :mod:`.envelope`) instead of
being chased at ``approach_speed``.  Pure numpy, no clock.
"""

from __future__ import annotations

import math

import numpy as np

from .environment import beyond, fast_force, SurfaceSnapshot
from .state import Cycle, ImpedanceState, LawConstants

#: an estimate starts where the pair's force exceeds this many ``env_f_gate`` (0.2 Nm at the
#: defaults: 8 std of the pair's 0.025 Nm noise, above its largest free-motion excursion,
#: 0.13 Nm, measured over the sweep's approaches), with or without the contact flag
START_GATE = 4.0
#: the held acceleration of the "beyond" diagnostic decays e-fold in this [s] (a sine's
#: acceleration passes zero twice a period; the grid's slowest motion has 5 s)
BEYOND_HOLD = 2.0


def _pair(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float
          ) -> tuple[np.ndarray, np.ndarray, float]:
    """The time-aligned pair ``(x_m, F_m)`` and its delay ``d`` [s] (module docstring)."""
    if cy.effort is not None:
        eff = st.eff_lag
        if not st.eff_started:
            eff.y = np.array(cy.effort, dtype=float)
            eff.yd = np.zeros(p.n)
            st.eff_started = True
        eff.update(cy.effort, dt)
        return cy.xq, p.neg_side * fast_force(cy.tau, cy.effort, eff.y), 0.0
    return st.lag.y[1], cy.F, p.lead


def surface_estimate(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The EKF's cycle: predict; a tracking joint without an estimate in hand starts one
    (``x_e = x_m - F_m / k0``, ``k0`` the last estimate or ``Kv``); tracking joints with a
    firm force (``F_m > env_f_gate``) update; joints without force clamp ``x_e >= x_m``.
    Sets ``cy.env_x``, ``cy.env_v`` (the surface predicted over the loop's delay, x
    coordinates), ``cy.env_k`` [Nm/rad], ``cy.env_hand`` and ``st.environment``; the
    adaptive law only (the constant baseline: nothing)."""
    c, env = p.cfg, st.env
    if not p.adaptive:
        # the constant-impedance baseline has no use for it (and no cost of it)
        cy.env_hand = np.zeros(p.n, bool)
        return
    x_m, f_m, d = _pair(p, st, cy, dt)
    st.env_pair = (x_m, f_m)
    any_seen = st.env_any or False
    # a contact starts the estimate when the pair's force is firm, before the observer's flag
    # (on 100000 N/m the flag comes 26 ms after the touch, 0.94 Nm in: the onset's ramp, the
    # one stretch where the joint moves against a surface that cannot follow it, is gone)
    touch = f_m > START_GATE * c.env_f_gate
    if not any_seen and not st.counts[2] and not np.count_nonzero(st.tracking | touch):
        # nothing estimated yet and nothing to start (free motion before the first touch)
        cy.env_hand = np.zeros(p.n, bool)
        return
    if any_seen:
        env.predict(dt)
    ok = ~cy.hold if cy.nbad else True
    recent = env.seen & (env.age < c.env_memory)
    new = (st.tracking | touch) & ~recent & ok
    if np.count_nonzero(new):
        th0 = np.where(env.seen, env.z[:, 3], math.log(p.kv_j))
        k0 = np.exp(th0)
        sx = np.maximum(np.abs(f_m), c.env_f_gate) / k0
        sth = np.where(env.seen, c.env_std_logk_known, c.env_std_logk)
        env.start(new, x_m - np.maximum(f_m, 0.0) / k0, th0,
                  (sx, c.env_std_v, c.env_std_a, sth), np.maximum(f_m, 0.0))
        st.env_any = True
    firm = f_m > c.env_f_gate
    # a contact the observer has not flagged yet goes on while the force stays firm
    going = env.seen & (env.age < 1.5 * dt)
    env.update(x_m, f_m, (st.tracking | touch | going) & firm & ok)
    env.clamp_free(x_m, ~firm & ok)
    P, z = env.P, env.z
    hand = env.seen & (env.age < c.env_memory) & (P[:, 3, 3] < c.env_k_gate ** 2)
    tau = d + c.servo_delay + dt
    cy.env_x, cy.env_v = env.predicted(tau)
    k = env.k
    cy.env_k, cy.env_hand = k, hand
    # target 7: the motion beyond what the loop can follow, judged over the admittance's
    # horizon (the observer's lag, the servo, the estimate's age: the bound's tau)
    tau_b = p.lead + c.servo_delay + (0.125 / c.obs_wn if c.obs_wn > 0 else 0.0) + c.ve_tau
    far, env.a_peak = beyond(z[:, 2], np.sqrt(np.maximum(P[:, 2, 2], 0.0)), k, tau_b,
                             cy.fd, env.a_peak, math.exp(-dt / BEYOND_HOLD))
    # ... or shown: the force lost while pressing on a surface estimated moving (faster than
    # half the approach speed), for env_memory after
    lost = ~firm & going & (cy.fd > 0.0) & (np.abs(z[:, 1]) > 0.5 * c.approach_speed)
    env.lost_for = np.where(lost, c.env_memory, np.maximum(env.lost_for - dt, 0.0))
    far = (far | (env.lost_for > 0.0)) & env.seen & (env.age < c.env_memory) & (cy.fd > 0.0)
    st.environment = SurfaceSnapshot(z.copy(), P, k, hand, p.side, p.L2, env.seen, far)


def surface_command(p: LawConstants, st: ImpedanceState, cy: Cycle, dt: float) -> None:
    """The command from the predicted surface (module docstring), blended with the
    admittance's by the weight ``w`` (``w' = +-1 / env_blend``, in ``[0, 1]``); tracking
    joints aim at ``Fd_eff`` through ``k_hat``, released and free joints with ``Fd > 0``
    re-approach the surface at ``approach_speed`` relative to it.  Off (``env_command``
    false): nothing changes."""
    c = p.cfg
    if not c.env_command:
        return
    hand = cy.env_hand & ~cy.hold if cy.nbad else cy.env_hand
    follow_c = hand & st.in_contact
    follow_r = hand & (st.in_release | st.in_free) & (cy.fd > 0.0)
    on = follow_c | follow_r
    dw = dt / c.env_blend
    w = np.clip(st.env_w + np.where(on, dw, -dw), 0.0, 1.0)
    st.env_w = w
    if not np.count_nonzero(w):
        st.env_u = np.zeros(p.n)
        return
    k, s = cy.env_k, p.side
    st.env_u = np.where(follow_c, np.clip(st.env_u + c.env_ki * cy.ef * dt, -cy.fd, cy.fd),
                        0.0)
    fd_c = cy.fd_eff + c.servo_delay * cy.dfd_ok / dt + st.env_u
    x_c = cy.env_x + fd_c / k
    # re-contact: the offset from the predicted surface closes at approach_speed
    off = np.where(st.env_gap_set, st.env_gap, s * st.q_out - cy.env_x)
    off = np.minimum(off + c.approach_speed * dt, cy.fd / k)
    st.env_gap = np.where(follow_r, off, 0.0)
    st.env_gap_set = follow_r
    x_c = np.where(follow_r, cy.env_x + off, x_c)
    # relative to the surface the command is slew-limited: the joint torque's fast part
    # carries the link's inertia, so a jerk of the command would feed back through it
    x_prev = s * st.q_out
    lo = x_prev + (cy.env_v - c.env_slew) * dt
    x_c = np.minimum(np.maximum(x_c, lo), lo + 2.0 * c.env_slew * dt)
    qc = np.where(w > 0.0, (1.0 - w) * cy.qc + w * (s * x_c), cy.qc)
    cy.qc = qc
    cy.vc = np.where(w > 0.0, (qc - st.q_out) / dt, cy.vc)
    if cy.n_free:
        # a free joint's reference follows the command, so the guarded approach resumes
        # from it once the estimate is no longer in hand
        cy.qr = np.where(st.in_free & (w > 0.0), qc, cy.qr)
