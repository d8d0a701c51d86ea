"""The law's stages one by one (core/law/stages.py, admittance.py, envelope.py), no ROS.

Each test builds the constants and state of a controller (two joints, sides +1 and -1 unless
stated), sets the state and the cycle's inputs a stage reads, runs that stage alone and checks
its rule against the equation in its docstring.  Units as in core/law/controller.py.
"""

import math

import numpy as np
import pytest

from collab_joint_force.core.law.controller import ImpedanceController
from collab_joint_force.core.law.config import ImpedanceConfig
from collab_joint_force.core.law.admittance import (adaptive_damping, gains_and_reference,
                                                    integrate)
from collab_joint_force.core.law.envelope import clamps_and_backoff, give_up, release_travel_bound
from collab_joint_force.core.law.status import (CLAMP_STEP, CLAMP_TRAVEL, PHASE_CONTACT,
                                                PHASE_FREE, PHASE_HOLD, PHASE_ONSET, PHASE_RELEASE)
from collab_joint_force.core.law.stages import (estimator_update, fd_ramp, force_errors,
                                                guarded_approach, lag_model, oscillation_guard,
                                                phases, read_inputs, stiffness_schedule,
                                                surface_velocity)
from collab_joint_force.core.law.state import commit, Cycle

DT = 0.002
L = 0.25
SIDE = np.array([1.0, -1.0])


def law(n=2, side=SIDE, q0=0.1, phase=None, **kw):
    """(constants, state) of a fresh controller; ``phase``: the joints' phases."""
    ctl = ImpedanceController(ImpedanceConfig(**kw), n, link_length=L, side=side)
    ctl.reset(q0)
    if phase is not None:
        ctl.state.set_phase(np.array(phase, dtype=np.int8))
    return ctl.consts, ctl.state


def cycle(**fields):
    fields.setdefault('ve', None)           # no surface velocity unless a test sets one
    cy = Cycle()
    for k, v in fields.items():
        setattr(cy, k, np.asarray(v) if isinstance(v, list) else v)
    return cy


def test_controller_views_read_the_state():
    ctl = ImpedanceController(ImpedanceConfig(), 2, link_length=L, side=SIDE)
    ctl.step(DT, [0.1, 0.2], None, [0.0, 0.0], [False, False], [1.0, 1.0], [0.11, 0.19])
    st = ctl.state
    assert ctl.q_out is st.q_out and ctl.phase is st.phase and ctl.est is st.est
    assert ctl.osc_events is st.osc_events and ctl.phi is st.phi
    assert np.array_equal(ctl.k_env, st.est.k / L ** 2)


# ------------------------------------------------------------------------------ inputs
def test_inputs_hold_a_nonfinite_joint_on_its_previous_inputs():
    p, st = law()
    st.q_prev, st.tau_prev = np.array([0.3, 0.4]), np.array([-1.0, 1.0])
    st.qr_prev, st.fd_prev, st.has_ref = np.array([0.5, 0.6]), np.array([1.5, 2.5]), True
    cy = read_inputs(p, st, [math.nan, 0.2], None, [-2.0, 3.0], [True, True], [2.0, 99.0],
                     [0.7, 0.8])
    assert list(cy.hold) == [True, False] and cy.rejected == ('nonfinite',)
    assert cy.q[0] == 0.3 and cy.q[1] == 0.2
    assert cy.fd[0] == 1.5 and cy.fd[1] == p.cfg.fd_max          # clamped to [0, fd_max]
    np.testing.assert_array_equal(cy.F, [1.0, 3.0])              # F = -s tau
    np.testing.assert_array_equal(cy.xq, [0.3, -0.2])            # xq = s q
    np.testing.assert_array_equal(st.q_prev, cy.q)


def test_inputs_first_reference_is_also_the_previous_one():
    p, st = law()
    cy = read_inputs(p, st, 0.1, None, 0.0, False, -1.0, [0.1021, 0.35])
    assert cy.nbad == 0 and cy.rejected == () and st.has_ref
    # joint 0 (surface toward +q): 2.1 mrad ahead, within a step: the reference's start;
    # joint 1 (toward -q): 0.25 rad behind the command, away from its surface: the same
    np.testing.assert_array_equal(st.qr_prev, [0.1021, 0.35])
    np.testing.assert_array_equal(cy.fd, [0.0, 0.0])


def test_inputs_first_reference_a_step_toward_the_surface_starts_from_the_command():
    p, st = law()
    read_inputs(p, st, 0.1, None, 0.0, False, 1.0, [0.25, -0.2])
    # both 0.15 / 0.3 rad ahead of the command toward their surfaces: steps from it
    np.testing.assert_array_equal(st.qr_prev, [0.1, 0.1])


# ------------------------------------------------------------------------------ Fd ramp
def test_fd_ramp_passes_the_rate_limited_part_and_ramps_the_step():
    p, st = law()
    st.fd_prev = np.array([0.0, 1.0])
    cy = cycle(fd=np.array([2.0, 1.01]))
    fd_ramp(p, st, cy, DT)
    lim = p.cfg.fd_rate_max * DT
    np.testing.assert_allclose(cy.dfd_ok, [lim, 0.01], rtol=1e-12)
    decay = math.exp(-DT / p.cfg.ramp_tau)
    np.testing.assert_allclose(cy.delta, [(2.0 - lim) * decay, 0.0], atol=1e-15)
    st.delta = cy.delta                                  # the ramp goes on decaying
    st.fd_prev = cy.fd
    fd_ramp(p, st, cy, DT)
    np.testing.assert_allclose(cy.delta[0], (2.0 - lim) * decay ** 2, rtol=1e-12)


# ------------------------------------------------------------------------------ phases
def _phase_cycle(p, flag, fd, F, q, delta=(0.0, 0.0), hold=(False, False)):
    q = np.asarray(q, float)
    return cycle(flag=np.array(flag), fd=np.asarray(fd, float), F=np.asarray(F, float),
                 xq=p.side * q, delta=np.asarray(delta, float), hold=np.array(hold))


def test_onset_ramps_fd_in_from_the_predicted_force_and_opens_the_estimator():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_FREE, PHASE_FREE])
    st.vc, st.phi = np.array([0.5, 0.5]), np.array([0.1, 0.1])
    st.lag.yd[0] = 0.0
    # joint 0 touches with q = q_out (no pending servo motion): predicted force = F;
    # joint 1 touches while held: nothing starts there
    cy = _phase_cycle(p, [True, True], [2.0, 2.0], [0.5, 0.5], [0.1, 0.1],
                      hold=[False, True])
    phases(p, st, cy, DT)
    assert list(st.phase) == [PHASE_ONSET, PHASE_FREE]
    np.testing.assert_allclose(cy.delta, [1.5, 0.0], rtol=1e-12)
    np.testing.assert_allclose(cy.fd_eff, [0.5, 2.0], rtol=1e-12)
    assert st.vc[0] == 0.0 and st.vc[1] == 0.5 and st.phi[0] == 0.0 and st.phi[1] == 0.1
    assert st.est_open[0] == p.cfg.est_open_time and st.est_hold[0] == p.cfg.est_holdoff
    assert st.est_holding and cy.changed is not None and list(cy.changed) == [True, False]


def test_onset_ramp_counts_the_pending_servo_motion_when_predicting():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_FREE, PHASE_FREE])
    st.lag.yd[0] = 0.0
    # the command is 1 mrad beyond the measured angle: k * 1e-3 more force is coming
    cy = _phase_cycle(p, [True, True], [2.0, 2.0], [0.5, 0.5], [0.099, 0.101])
    phases(p, st, cy, DT)
    k = st.k_sched
    np.testing.assert_allclose(cy.delta, 2.0 - np.minimum(0.5 + k * 1e-3, 2.0), rtol=1e-9)


def test_loss_enters_release_then_free_after_the_timeout():
    p, st = law(phase=[PHASE_CONTACT, PHASE_RELEASE])
    st.rel_timer = np.array([0.3, p.cfg.release_timeout - DT / 2])
    cy = _phase_cycle(p, [False, False], [1.0, 1.0], [0.0, 0.0], [0.1, 0.1])
    phases(p, st, cy, DT)
    assert list(st.phase) == [PHASE_RELEASE, PHASE_FREE]
    # joint 0's timer restarted at the loss (and counts this cycle, release being running)
    assert st.rel_timer[0] == DT and cy.n_free == 1 and cy.n_rel == 1


def test_onset_becomes_contact_once_the_ramp_is_done():
    p, st = law(phase=[PHASE_ONSET, PHASE_ONSET])
    cy = _phase_cycle(p, [True, True], [2.0, 2.0], [1.9, 1.9], [0.1, 0.1],
                      delta=[0.5 * (1e-3 + 0.02), 0.1])
    phases(p, st, cy, DT)
    assert list(st.phase) == [PHASE_CONTACT, PHASE_ONSET]


# ------------------------------------------------------------------------------ lag model
def test_lag_model_rows_follow_force_and_angle_at_their_bandwidths():
    p, st = law(q0=[0.0, 0.0])
    st.lag.y[:] = 0.0
    cy = cycle(F=np.array([1.0, 2.0]), xq=np.array([0.01, -0.02]))
    lag_model(p, st, cy, DT)
    wn = p.cfg.obs_wn
    # one semi-implicit Euler step from rest: y = wn^2 u dt^2 (row 0 at 4 wn)
    np.testing.assert_allclose(cy.y[0], (4 * wn) ** 2 * DT ** 2 * cy.F, rtol=1e-12)
    np.testing.assert_allclose(cy.y[1], wn ** 2 * DT ** 2 * cy.xq, rtol=1e-12)
    np.testing.assert_array_equal(cy.y[1], cy.y[2])
    np.testing.assert_array_equal(cy.y[3], 0.0)       # row 3 filters row 1 one cycle late
    for _ in range(2000):
        lag_model(p, st, cy, DT)
    np.testing.assert_allclose(cy.y, [cy.F, cy.xq, cy.xq, cy.xq], rtol=1e-6)


# ------------------------------------------------------------------------------ stiffness
def test_schedule_follows_a_stiffer_estimate_at_once_a_softer_one_slowly():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    st.est.k = np.array([1000.0, 100.0])
    st.k_sched = np.array([500.0, 400.0])
    cy = cycle(F=np.zeros(2), dfd_ok=np.zeros(2), hold=np.zeros(2, bool), nbad=0,
               y=np.zeros((3, 2)))
    stiffness_schedule(p, st, cy, DT)
    fall = math.exp(-DT / p.cfg.k_fall_tau)
    np.testing.assert_allclose(cy.k_s, [1000.0, 400.0 * fall], rtol=1e-12)
    assert st.k_sched is cy.k_s


def test_schedule_counts_fresh_onset_estimates_est_onset_bias_times():
    p, st = law(phase=[PHASE_ONSET, PHASE_ONSET])
    st.est.k = np.array([300.0, 300.0])
    st.k_sched = np.array([300.0, 300.0])
    st.est_holding, st.est_hold = True, np.array([0.05, 0.05])
    st.est.samples = np.array([3, 2])
    st.n_onset = np.array([2, 2])                    # joint 1 has no sample since onset
    cy = cycle(F=np.zeros(2), dfd_ok=np.zeros(2), hold=np.zeros(2, bool), nbad=0,
               y=np.zeros((3, 2)))
    stiffness_schedule(p, st, cy, DT)
    np.testing.assert_allclose(cy.k_s, [p.cfg.est_onset_bias * 300.0, 300.0])


def test_estimator_runs_every_est_every_cycles_on_the_accumulated_time():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    cy = cycle(F=np.full(2, 1.0), dfd_ok=np.zeros(2), hold=np.zeros(2, bool), nbad=0,
               y=np.zeros((3, 2)))
    st.est_open = np.array([1.0, 1.0])
    for i in range(p.cfg.est_every - 1):
        stiffness_schedule(p, st, cy, DT)
        assert st.est_count == i + 1
    np.testing.assert_array_equal(st.est_open, [1.0, 1.0])       # not updated yet
    stiffness_schedule(p, st, cy, DT)
    assert st.est_count == 0 and st.est_dt == 0.0
    np.testing.assert_allclose(st.est_open, 1.0 - p.cfg.est_every * DT, rtol=1e-12)


def test_estimator_window_reopens_while_fd_moves_and_holdoff_end_forgets():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    c = p.cfg
    st.est_dt = 4 * DT
    st.est_open = np.array([0.2, 0.2])
    st.est_holding, st.est_hold = True, np.array([2 * DT, 1.0])
    st.est.num, st.est.den = np.array([5.0, 5.0]), np.array([1.0, 1.0])
    fast = 2.0 * c.est_fd_rate * DT
    cy = cycle(F=np.full(2, 1.0), dfd_ok=np.array([fast, 0.0]), hold=np.zeros(2, bool),
               nbad=0, y=np.zeros((3, 2)))
    estimator_update(p, st, cy, DT)
    np.testing.assert_allclose(st.est_open, [c.est_open_time, 0.2 - 4 * DT], rtol=1e-12)
    # the hold-off of joint 0 ended in this update: its onset data is forgotten
    assert st.est.num[0] == 0.0 and st.est.num[1] == 5.0 and st.est_holding


# ------------------------------------------------------------------------------ force errors
def test_force_errors_predict_the_pending_force_servo_delay_ahead():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_CONTACT, PHASE_CONTACT])
    c = p.cfg
    st.g_prev = np.array([1.0, 0.0])
    y = np.zeros((3, 2))
    y[2] = [0.099, -0.1]                                  # H x_link lags joint 0 by 1 mrad
    k_s = np.array([600.0, 600.0])
    cy = cycle(dfd_ok=np.array([0.004, 0.0]), fd_eff=np.array([2.0, 2.0]),
               F=np.array([1.5, 1.8]), k_s=k_s, y=y, n_free=0)
    force_errors(p, st, cy, DT)
    g = cy.dfd_ok / DT
    np.testing.assert_allclose(cy.ef, [0.5, 0.2], rtol=1e-12)
    np.testing.assert_allclose(cy.ef_c, cy.ef - k_s * np.array([1e-3, 0.0])
                               + c.servo_delay * g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cy.g_ff, g + c.servo_delay / DT * (g - [1.0, 0.0]), rtol=1e-12)
    np.testing.assert_array_equal(st.g_prev, g)


def test_force_errors_predict_a_moving_surface_where_the_command_will_meet_it():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_CONTACT, PHASE_CONTACT])
    c = p.cfg
    y = np.zeros((4, 2))
    y[2] = [0.1, -0.1]
    k_s = np.array([600.0, 600.0])
    base = dict(dfd_ok=np.zeros(2), fd_eff=np.full(2, 2.0), F=np.full(2, 2.0), k_s=k_s, y=y,
                n_free=0)
    cy0 = cycle(**base)
    force_errors(p, st, cy0, DT)
    cy = cycle(ve=np.array([0.01, -0.02]), **base)
    force_errors(p, st, cy, DT)
    tau_h = p.lead + c.servo_delay + 0.125 / c.obs_wn + c.ve_tau
    np.testing.assert_allclose(cy.ef_c - cy0.ef_c, k_s * tau_h * cy.ve, rtol=1e-12)
    np.testing.assert_array_equal(cy.ef, cy0.ef)          # the measured error is unchanged


def test_force_errors_without_predictor_and_zero_in_free_motion():
    p, st = law(phase=[PHASE_FREE, PHASE_CONTACT], lag_comp='none', k_env_max=1.0e4)
    cy = cycle(dfd_ok=np.zeros(2), fd_eff=np.array([2.0, 2.0]), F=np.array([0.0, 1.5]),
               k_s=np.full(2, 600.0), y=np.ones((3, 2)), n_free=1)
    force_errors(p, st, cy, DT)
    np.testing.assert_array_equal(cy.ef, [0.0, 0.5])
    np.testing.assert_array_equal(cy.ef_c, cy.ef)


# ------------------------------------------------------------------------------ oscillation
def test_oscillation_guard_raises_the_scheduled_stiffness_and_forgets_the_data():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    c = p.cfg
    k0 = np.array([500.0, 500.0])
    st.est.num = np.array([3.0, 3.0])
    fired_at = None
    for i in range(400):                         # joint 0: +-0.5 Nm square wave at 5 Hz
        ef = np.array([0.5 if (i // 50) % 2 == 0 else -0.5, 0.0])
        cy = cycle(ef=ef, k_s=k0.copy(), n_free=0)
        oscillation_guard(p, st, cy, DT)
        if st.osc_events[0]:
            fired_at = i
            break
    assert fired_at is not None and st.osc_events[1] == 0
    np.testing.assert_allclose(cy.k_s, [c.osc_k_gain * 500.0, 500.0])
    assert st.k_sched is cy.k_s and st.est.num[0] == 0.0 and st.est.num[1] == 3.0


def test_oscillation_guard_off_for_the_constant_law():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], law='constant', lag_comp='none',
                k_env_max=1.0e4)
    for i in range(200):
        cy = cycle(ef=np.full(2, 0.5 if (i // 50) % 2 == 0 else -0.5), k_s=np.ones(2),
                   n_free=0)
        oscillation_guard(p, st, cy, DT)
    assert not st.osc_events.any()


# ------------------------------------------------------------------------------ gains
def test_gains_scale_with_stiffness_in_contact_unscaled_free_and_reference_velocity():
    p, st = law(n=3, side=[1.0, -1.0, 1.0], phase=[PHASE_CONTACT, PHASE_FREE, PHASE_RELEASE])
    c = p.cfg
    st.qr_prev = np.array([0.0, 0.0, 0.0])
    st.vr_prev = np.array([0.1, 0.0, 0.0])
    k_s = np.array([1200.0, 1200.0, 1200.0])
    cy = cycle(k_s=k_s, g_ff=np.array([3.0, 3.0, 3.0]), qr=np.array([0.0, 0.001, 0.0]),
               n_free=1, n_rel=1, changed=None)
    gains_and_reference(p, st, cy, DT)
    scale = k_s[0] * p.inv_kd
    np.testing.assert_allclose(cy.m_s, [c.M * scale, c.M, c.M * scale], rtol=1e-12)
    np.testing.assert_allclose(cy.b_s, [c.B * scale, c.B, c.B * scale], rtol=1e-12)
    np.testing.assert_allclose(cy.vr, [3.0 / 1200.0, 0.001 / DT, 0.0], rtol=1e-12)
    np.testing.assert_allclose(cy.ar, (cy.vr - st.vr_prev) / DT, rtol=1e-12)


def test_gains_feed_the_surface_velocity_forward_in_contact():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    st.vr_prev = np.zeros(2)
    cy = cycle(k_s=np.full(2, 600.0), g_ff=np.zeros(2), qr=np.zeros(2), n_free=0, n_rel=0,
               changed=None, ve=np.array([0.01, 0.02]))
    gains_and_reference(p, st, cy, DT)
    np.testing.assert_allclose(cy.vr, SIDE * cy.ve, rtol=1e-12)   # qr' = s ve (x -> q)


def test_gains_reference_step_has_no_feedforward_and_phase_change_no_acceleration():
    p, st = law(phase=[PHASE_FREE, PHASE_ONSET])
    st.qr_prev = np.zeros(2)
    st.vr_prev = np.array([0.0, 0.5])
    cy = cycle(k_s=np.full(2, 600.0), g_ff=np.zeros(2),
               qr=np.array([2.0 * p.cfg.v_max * DT, 0.0]), n_free=1, n_rel=0,
               changed=np.array([False, True]))
    gains_and_reference(p, st, cy, DT)
    np.testing.assert_array_equal(cy.vr, [0.0, 0.0])
    np.testing.assert_array_equal(cy.ar, [0.0, 0.0])     # vr_prev := vr where changed


def test_gains_fixed_for_the_constant_law_reference_on_nominal_kv():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], law='constant', lag_comp='none',
                k_env_max=1.0e4)
    cy = cycle(k_s=np.full(2, 50.0), g_ff=np.array([2.0, 2.0]), qr=np.zeros(2), n_free=0,
               n_rel=0, changed=None)
    gains_and_reference(p, st, cy, DT)
    assert cy.m_s == p.cfg.M and cy.b_s == p.cfg.B
    np.testing.assert_allclose(cy.vr, SIDE * 2.0 / (p.cfg.Kv * L ** 2), rtol=1e-12)


# ------------------------------------------------------------------------------ Phi
def test_phi_grows_near_the_target_in_contact_and_unwinds_always():
    phase = [PHASE_CONTACT, PHASE_CONTACT, PHASE_CONTACT, PHASE_FREE]
    p, st = law(n=4, side=[1.0] * 4, phase=phase)
    c = p.cfg
    st.phi = np.array([0.0, 0.1, 0.1, 0.1])
    # near; far and winding further; far but unwinding; free
    st.ef_prev = np.array([0.05, 1.0, -1.0, 0.05])
    b_s = np.full(4, 40.0)
    cy = cycle(b_s=b_s, n_free=1)
    adaptive_damping(p, st, cy)
    expect = np.array([c.sigma * 0.05 / 40.0, 0.1, 0.1 - c.sigma / 40.0, 0.0])
    np.testing.assert_allclose(cy.phi, expect, rtol=1e-12)
    np.testing.assert_array_equal(cy.sp, p.side * cy.phi)


def test_phi_frozen_after_a_clamp_and_bounded_by_phi_max():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    c = p.cfg
    st.phi = np.array([c.phi_max, 0.0])
    st.ef_prev = np.array([0.05, 0.05])
    st.clamped, st.clamp_prev = True, np.array([0, CLAMP_STEP])
    cy = cycle(b_s=np.full(2, 1e-3), n_free=0)
    adaptive_damping(p, st, cy)
    np.testing.assert_array_equal(cy.phi, [c.phi_max, 0.0])


def test_phi_is_zero_for_the_constant_law():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], law='constant', lag_comp='none',
                k_env_max=1.0e4)
    st.ef_prev = np.array([0.05, 0.05])
    cy = cycle(b_s=p.cfg.B, n_free=0)
    adaptive_damping(p, st, cy)
    assert cy.sp == 0.0 and not cy.phi.any()


# ------------------------------------------------------------------------------ integration
def test_integration_is_the_admittance_equation_and_stays_on_its_reference():
    p, st = law(q0=[0.1, 0.2], phase=[PHASE_CONTACT, PHASE_FREE])
    c = p.cfg
    st.vc = np.array([0.01, 0.02])
    m_s = np.array([2.0, c.M])
    cy = cycle(ar=np.array([0.5, 0.0]), ef_c=np.array([0.3, 0.0]), m_s=m_s,
               vr_prev=np.array([0.0, 0.02]), sp=np.array([0.004, 0.0]),
               qr_prev=np.array([0.0, 0.2]), n_free=1)
    integrate(p, st, cy, DT)
    acc0 = 0.5 + 0.3 / 2.0 - (c.B / c.M) * (0.01 - 0.004)
    np.testing.assert_allclose(cy.vc, [0.01 + acc0 * DT, 0.02], rtol=1e-12)
    np.testing.assert_allclose(cy.qc, [0.1 + cy.vc[0] * DT, 0.2 + 0.02 * DT], rtol=1e-12)
    # free joint off its reference: the K_free spring pulls it back
    st.q_out = np.array([0.1, 0.21])
    integrate(p, st, cy, DT)
    acc1 = -c.K_free * 0.01 / c.M
    np.testing.assert_allclose(cy.vc[1], 0.02 + acc1 * DT, rtol=1e-9)


# ------------------------------------------------------------------------------ travel
def test_release_travel_bounds_the_command_beyond_the_last_firm_position():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_RELEASE, PHASE_CONTACT])
    c = p.cfg
    st.rel_origin = np.array([0.09, 0.1])
    st.q_out = np.array([0.1, 0.1])
    qc = np.array([0.09 + c.release_travel + 0.001, 0.1 - c.release_travel - 0.002])
    cy = cycle(F=np.array([0.0, 0.0]), fd_eff=np.array([1.0, 1.0]), qc=qc.copy(),
               vc=np.array([0.5, -1.0]), n_free=0)
    release_travel_bound(p, st, cy, DT)
    bound = np.array([0.09 + c.release_travel, 0.1 - c.release_travel])
    np.testing.assert_allclose(cy.qc, bound, rtol=1e-12)
    np.testing.assert_allclose(cy.vc, (bound - 0.1) / DT, rtol=1e-9)
    assert list(cy.over) == [True, True]


def test_release_travel_origin_follows_a_firm_force():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_CONTACT, PHASE_CONTACT])
    st.rel_origin = np.array([0.0, 0.0])
    cy = cycle(F=np.array([0.5, 0.0]), fd_eff=np.array([1.0, 1.0]),
               qc=np.array([0.105, -0.03]), vc=np.zeros(2), n_free=0)
    release_travel_bound(p, st, cy, DT)
    np.testing.assert_array_equal(st.rel_origin, [0.1, 0.0])   # joint 1 (side -1) bounded
    assert list(cy.over) == [False, True]


# ------------------------------------------------------------------------------ clamps
def test_clamps_limit_the_step_and_back_calculate_the_velocity():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_CONTACT, PHASE_CONTACT])
    c = p.cfg
    qc = np.array([0.1 + 0.01, 0.1 + 0.0001])
    cy = cycle(qc=qc, vc=(qc - 0.1) / DT, hold=np.zeros(2, bool), nbad=0, over=None,
               F=np.zeros(2), fd=np.ones(2), total=np.zeros(2))
    clamps_and_backoff(p, st, cy, DT)
    step = min(c.step_max, c.v_max * DT)
    np.testing.assert_allclose(cy.q_out, [0.1 + step, qc[1]], rtol=1e-12)
    np.testing.assert_allclose(cy.v_out, [step / DT, cy.vc[1]], rtol=1e-9)
    assert cy.flags[0] != 0 and cy.flags[1] == 0 and st.clamped


def test_clamps_hold_frozen_joints_and_given_up_ones_back_off_on_good_input():
    p, st = law(n=3, side=[1.0, -1.0, 1.0], q0=[0.1, 0.1, 0.1],
                phase=[PHASE_HOLD, PHASE_HOLD, PHASE_HOLD])
    c = p.cfg
    qc = np.full(3, 0.101)
    # joints 0, 1 press harder than Fd, joint 2 has a bad input this cycle
    cy = cycle(qc=qc, vc=np.full(3, 0.5), hold=np.ones(3, bool), nbad=1,
               over=np.array([True, False, False]), F=np.full(3, 3.0), fd=np.ones(3),
               total=np.array([0.0, 0.0, math.nan]))
    clamps_and_backoff(p, st, cy, DT)
    back = c.backoff_speed * DT
    np.testing.assert_allclose(cy.q_out, [0.1 - back, 0.1 + back, 0.1], rtol=1e-12)
    np.testing.assert_array_equal(cy.v_out, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(cy.flags, [0, 0, 0])


def test_clamps_flag_the_travel_bound():
    p, st = law(q0=[0.1, 0.1], phase=[PHASE_RELEASE, PHASE_CONTACT])
    cy = cycle(qc=np.full(2, 0.1), vc=np.zeros(2), hold=np.zeros(2, bool), nbad=0,
               over=np.array([True, False]), F=np.zeros(2), fd=np.ones(2),
               total=np.zeros(2))
    clamps_and_backoff(p, st, cy, DT)
    np.testing.assert_array_equal(cy.flags, [CLAMP_TRAVEL, 0])


# ------------------------------------------------------------------------------ give up
@pytest.mark.parametrize('ef, expect', [(11.0, PHASE_HOLD), (9.0, PHASE_CONTACT)])
def test_give_up_after_ef_max_time_over_ef_max(ef, expect):
    p, st = law(phase=[PHASE_CONTACT, PHASE_FREE])
    c = p.cfg
    n = int(math.ceil(c.ef_max_time / DT)) + 1
    rejected = ()
    for _ in range(n):
        cy = cycle(ef=np.array([ef, 50.0]), rejected=())
        give_up(p, st, cy, DT)
        rejected = rejected + cy.rejected
    assert st.phase[0] == expect and st.phase[1] == PHASE_FREE      # free joints never
    assert (rejected == ('ef_max',)) == (expect == PHASE_HOLD)


def test_give_up_timer_restarts_when_the_error_drops():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT])
    half = int(0.75 * p.cfg.ef_max_time / DT)
    for k in range(3 * half):
        cy = cycle(ef=np.array([11.0 if (k // half) % 2 == 0 else 0.0, 0.0]), rejected=())
        give_up(p, st, cy, DT)
    assert st.phase[0] == PHASE_CONTACT


# ------------------------------------------------------------------------------ commit
def test_commit_stores_the_cycle_and_drops_the_ramp_off_tracking_joints():
    p, st = law(phase=[PHASE_ONSET, PHASE_FREE])
    cy = cycle(q_out=np.array([0.2, 0.3]), v_out=np.array([0.1, 0.0]), phi=np.zeros(2),
               delta=np.array([0.5, 0.5]), changed=None, n_free=1, n_rel=0,
               fd=np.array([1.0, 1.0]), ef_c=np.array([0.1, 0.0]), qr=np.array([0.2, 0.3]),
               vr=np.zeros(2), flags=np.zeros(2, dtype=np.int64))
    commit(p, st, cy)
    np.testing.assert_array_equal(st.delta, [0.5, 0.0])
    assert st.q_out is cy.q_out and st.vc is cy.v_out and st.ef_prev is cy.ef_c


# ------------------------------------------------------------------------------ approach
def test_guarded_approach_limits_the_reference_toward_the_surface_with_fd_set():
    p, st = law(n=3, side=[1.0, -1.0, 1.0], phase=[PHASE_FREE, PHASE_FREE, PHASE_FREE],
                approach_speed=0.02)
    st.qr_prev = np.array([0.1, 0.1, 0.1])
    lim = 0.02 * DT
    cy = cycle(fd=np.array([1.0, 1.0, 0.0]), qr=np.array([0.3, 0.3, 0.3]), n_free=3)
    guarded_approach(p, st, cy, DT)
    # joint 0: toward its surface (+q), limited; joint 1: away from its (-q side), free;
    # joint 2: no desired force, free
    np.testing.assert_allclose(cy.qr, [0.1 + lim, 0.3, 0.3], rtol=1e-12)
    np.testing.assert_array_equal(st.approach, [0.02, 0.02, 0.0])
    cy = cycle(fd=np.array([1.0, 1.0, 0.0]), qr=np.array([0.1, 0.1 - 0.5 * lim, 0.1]),
               n_free=3)
    guarded_approach(p, st, cy, DT)                       # within the limit: untouched
    np.testing.assert_array_equal(cy.qr, [0.1, 0.1 - 0.5 * lim, 0.1])
    st.set_phase(np.array([PHASE_CONTACT] * 3, dtype=np.int8))
    guarded_approach(p, st, cycle(fd=np.ones(3), qr=np.full(3, 0.3), n_free=0), DT)
    assert not st.guarding and not st.approach.any()


# ------------------------------------------------------------------------------ surface velocity
def _lag_rates(st, xdot, fdot):
    st.lag.yd[3] = xdot
    st.lag.yd[0] = fdot


def test_surface_velocity_is_link_rate_minus_force_rate_over_k_once_settled():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], ve_dead=0.0, ve_noise_k=0.0,
                ve_acc=1e6)
    c = p.cfg
    k_s = np.array([600.0, 600.0])
    _lag_rates(st, np.array([0.02, 0.02]), np.array([6.0, 0.0]))
    st.since_onset = np.array([0.0, c.est_open_time + 0.1])   # joint 0 is still settling
    cy = cycle(n_free=0, k_s=k_s)
    surface_velocity(p, st, cy, DT)
    a = DT / (c.ve_tau + DT)
    np.testing.assert_allclose(cy.ve, [0.0, a * 0.02], rtol=1e-12)
    for _ in range(400):
        surface_velocity(p, st, cy := cycle(n_free=0, k_s=k_s), DT)
    # joint 1: the link moves 0.02 rad/s with no force change: the surface moves with it
    np.testing.assert_allclose(cy.ve[1], 0.02, rtol=1e-6)
    assert st.learnt[0] and st.learnt[1]                   # both contacts have lasted
    np.testing.assert_allclose(st.ve[0], 0.02 - 6.0 / 600.0, rtol=1e-6)   # x' - F'/k


def test_surface_velocity_dead_band_rate_limit_and_release():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], ve_dead=0.003, ve_noise_k=0.0,
                ve_acc=0.4)
    k_s = np.full(2, 600.0)
    st.since_onset = np.full(2, 10.0)
    _lag_rates(st, np.array([0.002, 0.05]), np.zeros(2))
    cy = cycle(n_free=0, k_s=k_s)
    surface_velocity(p, st, cy, DT)
    assert st.ve[1] == pytest.approx(0.4 * DT)              # slew-limited
    for _ in range(400):
        surface_velocity(p, st, cy := cycle(n_free=0, k_s=k_s), DT)
    assert cy.ve[0] == 0.0                                  # 2 mm/s-ish: inside the band
    assert cy.ve[1] == pytest.approx(0.05 - 0.003, rel=1e-6)
    st.set_phase(np.array([PHASE_RELEASE, PHASE_FREE], dtype=np.int8))
    surface_velocity(p, st, cy := cycle(n_free=1, k_s=k_s), DT)
    np.testing.assert_array_equal(cy.ve, 0.0)
    np.testing.assert_array_equal(st.ve, 0.0)


def test_surface_velocity_noise_widens_the_dead_band():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], ve_dead=0.0, ve_noise_k=4.0,
                ve_acc=1e6)
    rng = np.random.default_rng(1)
    k_s = np.full(2, 600.0)
    st.since_onset = np.full(2, 10.0)
    out = []
    for _ in range(2000):                                   # zero-mean noise on joint 0
        _lag_rates(st, np.array([0.02 * rng.standard_normal(), 0.0]), np.zeros(2))
        surface_velocity(p, st, cy := cycle(n_free=0, k_s=k_s), DT)
        out.append(cy.ve[0])
    assert np.mean(np.abs(out[500:])) < 1e-3 * 0.02         # noise is not motion
    assert st.ve_var[0] > 0.0 and st.ve_var[1] == 0.0


def test_surface_velocity_off_and_for_the_constant_law():
    for kw in ({'ve_ff': 0.0}, {'law': 'constant', 'lag_comp': 'none', 'k_env_max': 1.0e4}):
        p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], **kw)
        cy = cycle(n_free=0, k_s=np.full(2, 600.0))
        surface_velocity(p, st, cy, DT)
        assert cy.ve is None


def test_recontact_keeps_the_estimate_near_what_was_learnt():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], est_recontact=2.0)
    st.recontact = np.array([True, False])
    st.since_onset = np.zeros(2)
    st.k_onset = np.array([600.0, 600.0])
    st.est.k = np.array([6000.0, 6000.0])                   # read 10x stiff at the onset
    st.est_dt = DT
    cy = cycle(F=np.ones(2), dfd_ok=np.zeros(2), hold=np.zeros(2, bool), nbad=0,
               y=np.zeros((4, 2)))
    estimator_update(p, st, cy, DT)
    np.testing.assert_allclose(st.est.k, [1200.0, 6000.0])


def test_surface_velocity_switched_off_at_run_time_feeds_nothing_forward():
    p, st = law(phase=[PHASE_CONTACT, PHASE_CONTACT], ve_dead=0.0, ve_noise_k=0.0)
    st.since_onset = np.full(2, 10.0)
    _lag_rates(st, np.array([0.02, 0.02]), np.zeros(2))
    for _ in range(50):
        surface_velocity(p, st, cycle(n_free=0, k_s=np.full(2, 600.0)), DT)
    assert np.count_nonzero(st.ve_used) == 2
    ctl = ImpedanceController(ImpedanceConfig(ve_ff=0.0), 2, link_length=L, side=SIDE)
    cy = cycle(n_free=0, k_s=np.full(2, 600.0))
    surface_velocity(ctl.consts, st, cy, DT)
    assert cy.ve is None and not st.ve_used.any() and not st.ve.any()


def test_surface_velocity_skips_free_motion():
    p, st = law(phase=[PHASE_FREE, PHASE_FREE])
    st.since_onset = np.full(2, 0.3)
    _lag_rates(st, np.array([0.02, 0.02]), np.zeros(2))
    cy = cycle(n_free=2, k_s=np.full(2, 600.0))
    surface_velocity(p, st, cy, DT)
    assert cy.ve is None and not st.ve.any()
    np.testing.assert_array_equal(st.since_onset, 0.3)     # contact time only
