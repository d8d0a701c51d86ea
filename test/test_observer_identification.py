"""Payload and friction identification (issue 13) on the simulated joint, no ROS.

The observer starts with the issue's wrong model: load mass +20 % (1.8 vs 1.5 kg) and the
friction model +30 % (a 0.74 Nm gravity error, a false contact held through free motion).
Targets: after one identify on <= 5 s of free motion the mass within 3 % and friction within
15 %, then 60 s of free motion with the residual peak <= 0.1 Nm and no false contact, and the
paper's 4.1 step still flagged within 15 ms; in continuous mode the false contact lasts <= 2 s
and a still_medium-like contact ramp is still flagged within 30 ms. The figures are printed.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Callable, Optional

import numpy as np
import pytest

from collab_joint_force.core import metrics as cm
from collab_joint_force.core.observer.contact import ContactParams
from collab_joint_force.core.dynamics import SingleJoint
from collab_joint_force.core.sim.environment import Surface
from collab_joint_force.core.observer.momentum import MomentumObserver, ObserverParams
from collab_joint_force.core.observer.payload import PayloadIdentifier
from collab_joint_force.core.sim.plant import FlexibleJointPlant, PlantConfig

DT = 0.002
KA, KB = 8000.0, 2.0 / math.sqrt(8000.0)   # the demo's paper_4_1 gains (zeta = 1)
TRUE = np.array([1.5, 0.05, 0.02])          # the plant's load, link Coulomb and viscous
WRONG = TRUE * np.array([1.2, 1.3, 1.3])


def sweep(t: float) -> float:
    """Free motion through the workspace (issue 3's trajectory)."""
    return 0.3 * math.sin(2 * math.pi * 0.25 * t) + 0.4 * math.sin(2 * math.pi * 0.05 * t)


class Rig:
    """Plant, observer with the wrong model and identifier, stepped together at 2 ms."""

    def __init__(self, cfg: PlantConfig = PlantConfig(), threshold: float = 0.3,
                 theta: np.ndarray = WRONG, continuous: bool = False) -> None:
        self.plant = FlexibleJointPlant(cfg, None, None, seed=0)
        self.plant.reset(sweep(0.0))
        self.params = ObserverParams(Ka=KA, Kb=KB, friction_fc=theta[1], friction_fv=theta[2])
        self.obs = MomentumObserver(SingleJoint(mass=theta[0]), self.params,
                                    ContactParams(threshold=threshold))
        self.ident = PayloadIdentifier(SingleJoint(mass=theta[0]), theta, [KA], [KB])
        self.ident.set_continuous(continuous)
        self.theta = np.array(theta, dtype=float)
        self.applied = 0

    def apply(self, theta: np.ndarray, restart: bool = True) -> None:
        """What the node does through its parameters: model and friction swapped bumplessly."""
        self.theta = np.array(theta, dtype=float)
        self.obs.set_model(SingleJoint(mass=theta[0]))
        self.obs.reconfigure(replace(self.params, friction_fc=theta[1], friction_fv=theta[2]))
        self.ident.set_theta(theta, restart)
        self.applied += 1

    def run(self, seconds: float, ref: Callable[[float], float],
            continuous_period: Optional[float] = None) -> dict:
        n = int(round(seconds / DT))
        out = {k: np.empty(n) for k in ('t', 'r', 'tau')}
        out['flag'] = np.zeros(n, dtype=bool)
        next_apply = self.plant.t
        for k in range(n):
            self.plant.step(DT, ref(self.plant.t + DT))
            m = self.plant.measure()
            q, qd, tau = np.array([m.position]), np.array([m.velocity]), np.array([m.effort])
            res = self.obs.step(m.t, q, qd, tau)
            self.ident.step(m.t, q, qd, tau, bool(res.contact.any()))
            if continuous_period is not None and m.t >= next_apply:
                next_apply = m.t + continuous_period
                new = self.ident.proposal()
                if new is not None:
                    self.apply(new, restart=False)
            out['t'][k], out['r'][k], out['flag'][k] = m.t, res.r[0], res.contact[0]
            out['tau'][k] = self.plant.truth().tau_ext
        return out


def friction_error(theta: np.ndarray, v: np.ndarray) -> float:
    """rms error of the friction torque over the velocities ``v``, relative to its rms."""
    true = TRUE[1] * np.tanh(v / 0.002) + TRUE[2] * v
    est = theta[1] * np.tanh(v / 0.01) + theta[2] * v
    return float(np.sqrt(np.mean((est - true) ** 2)) / np.sqrt(np.mean(true ** 2)))


def false_contact_s(run: dict, threshold: float) -> float:
    return float(np.sum(run['flag'] & (np.abs(run['tau']) < threshold)) * DT)


@pytest.fixture(scope='module')
def identified() -> tuple:
    rig = Rig()
    before = rig.run(5.0, sweep)
    res = rig.ident.identify(max_rms=0.15)
    return rig, before, res


def test_identify_on_5s_of_free_motion(identified: tuple) -> None:
    rig, before, res = identified
    assert before['flag'][-1], 'the wrong model should hold a false contact (the issue)'
    _t, _phi, _y, _q, qd, _ = rig.ident.window()
    ferr = friction_error(res.theta, qd[:, 0])
    print(f'identify: {res.summary()}')
    print(f'errors: mass {100 * (res.theta[0] / TRUE[0] - 1):+.2f} %, Coulomb '
          f'{100 * (res.theta[1] / TRUE[1] - 1):+.1f} %, viscous '
          f'{100 * (res.theta[2] / TRUE[2] - 1):+.1f} %, friction torque rms {100 * ferr:.1f} %')
    assert res.ok, res.reason
    assert res.span_s <= 5.0 + 1e-9
    assert abs(res.theta[0] / TRUE[0] - 1.0) <= 0.03
    assert abs(res.theta[1] / TRUE[1] - 1.0) <= 0.15
    assert ferr <= 0.15
    # viscous alone: at 2 ms sampling the residual carries ~0.006 q' more than the plant's own
    # viscous friction (it vanishes at 0.25 ms sampling), the fit absorbs it: bounded, not 15 %
    assert abs(res.theta[2] / TRUE[2] - 1.0) <= 0.4
    assert res.rms_after < 0.1 * res.rms_before
    assert res.condition < 100.0


def test_after_identify_60s_clean_and_the_step_still_detected(identified: tuple) -> None:
    rig, _before, res = identified
    rig.apply(res.theta)
    free = rig.run(60.0, lambda t: sweep(t))
    settle = free['t'] >= free['t'][0] + 0.5    # the old model's estimate decays first
    peak = float(np.max(np.abs(free['r'][settle])))
    edges = cm.false_contacts(free['t'], free['flag'], free['tau'], 0.3)
    late = int(np.sum(cm.rising_edges(free['t'], free['flag']) > free['t'][0] + 0.01))
    print(f'after identify: free residual peak {peak:.4f} Nm (from 0.5 s), flag released at '
          f'{free["t"][np.argmax(~free["flag"])] - free["t"][0]:.3f} s, new false contacts '
          f'{late} in 60 s')
    assert peak <= 0.1
    assert edges <= 1 and late == 0, 'a false contact after the identification'
    # hold, then the paper's 4.1 step of 3 Nm
    hold_q = sweep(rig.plant.t)
    rig.run(1.0, lambda t: hold_q)
    t_step = rig.plant.t + 0.5
    rig.plant.set_disturbance({'type': 'steps', 'times': [t_step], 'values': [3.0],
                               'initial': 0.0})
    step = rig.run(1.0, lambda t: hold_q)
    latency = cm.detection_latency(step['t'], step['tau'], step['flag'], 0.3)
    print(f'4.1 step detected after {1e3 * latency:.1f} ms')
    assert latency <= 0.015


def test_continuous_mode_clears_the_false_contact_without_blinding() -> None:
    rig = Rig(continuous=True)
    free = rig.run(60.0, sweep, continuous_period=0.5)
    fcs = false_contact_s(free, 0.3)
    peak = float(np.max(np.abs(free['r'][free['t'] > 10.0])))
    print(f'continuous: false_contact_s {fcs:.3f} s over 60 s, applied {rig.applied} times, '
          f'theta {np.round(rig.theta, 5)}, residual peak after 10 s {peak:.4f} Nm')
    assert fcs <= 2.0
    # a still_medium-like contact: 10000 N/m at the link end, approached at 0.01 rad/s
    q_now = rig.plant.truth().q
    rig.plant.set_surface(Surface(position=q_now + 0.004, stiffness=10000.0, length=0.25,
                                  side=1))
    t0 = rig.plant.t
    contact = rig.run(1.5, lambda t: q_now + 0.01 * (t - t0), continuous_period=0.5)
    latency = cm.detection_latency(contact['t'], contact['tau'], contact['flag'], 0.3)
    print(f'continuous: contact ramp flagged after {1e3 * latency:.1f} ms')
    assert latency <= 0.030


def test_identify_refuses_without_enough_motion() -> None:
    rig = Rig()
    rig.run(3.0, lambda t: 0.05 * math.sin(2 * math.pi * 0.25 * t))
    res = rig.ident.identify()
    print(res.reason)
    assert not res.ok
    assert 'needs 2 s of free motion over 0.2 rad' in res.reason


def test_model_error_fit_of_a_held_flag() -> None:
    rig = Rig()
    rig.run(2.0, sweep)
    fit = rig.ident.fit_result
    print(fit.summary(rig.ident.names))
    assert fit.model_error and fit.r2 > 0.99
    assert abs(fit.theta_fit[0] / TRUE[0] - 1.0) < 0.03
    # a real contact on a held joint: held flag, but no motion, so no model-error verdict
    rig = Rig(theta=TRUE)
    rig.plant.set_disturbance({'type': 'steps', 'times': [0.5], 'values': [2.0],
                               'initial': 0.0})
    rig.run(2.5, lambda t: sweep(0.0))
    fit = rig.ident.fit_result
    assert fit is not None and not fit.model_error
    # a steady push of 2 Nm while the joint moves through the workspace: no model error
    # either (a constant fits it better than the load's cos q)
    rig = Rig(theta=TRUE)
    rig.plant.set_disturbance({'type': 'steps', 'times': [0.5], 'values': [2.0],
                               'initial': 0.0})
    flags = rig.run(4.0, sweep)['flag']
    fit = rig.ident.fit_result
    print('steady push in motion:', fit.summary(rig.ident.names))
    assert flags[-1] and fit.q_range[0] > 0.2 and fit.r2 > 0.9 and not fit.model_error


def test_sixteen_bit_encoder_needs_the_proposed_threshold() -> None:
    from collab_joint_force.core.observer.limits import proposed_threshold, resolution_reasons
    from collab_joint_force.core.sim.plant_config import torque_resolution
    cfg = PlantConfig(link_encoder_bits=16)
    res = torque_resolution(cfg)
    assert res == pytest.approx(1e4 * 2 * math.pi / 2 ** 16)
    assert resolution_reasons(0.08, res) and not resolution_reasons(0.08, 0.03)
    counts = {}
    for thr in (0.08, proposed_threshold(res)):
        rig = Rig(cfg, threshold=thr, theta=TRUE)
        free = rig.run(60.0 if thr > 1.0 else 9.0, sweep)
        counts[thr] = (cm.false_contacts(free['t'], free['flag'], free['tau'], thr),
                       float(np.max(np.abs(free['r'][free['t'] > 0.5]))))
    print('16-bit link encoder: (false contacts, free residual peak) per threshold', counts)
    assert counts[0.08][0] > 0
    assert counts[proposed_threshold(res)][0] == 0


def test_two_link_load_and_per_joint_friction() -> None:
    """The rigid 2R arm (exact model, torque noise 0.01 Nm) tracking sweeps on both joints;
    the observer's m2 is +20 % and its friction +30 %: one identify on 5 s."""
    from collab_joint_force.core.dynamics import TwoLinkPlanar
    true = TwoLinkPlanar()
    fc, fv, veps = np.array([0.05, 0.03]), np.array([0.02, 0.01]), 0.01
    theta_true = np.concatenate(([true.m2], fc, fv))
    wrong = replace(true, m2=1.2 * true.m2)
    ident = PayloadIdentifier(wrong, np.concatenate(([wrong.m2], 1.3 * fc, 1.3 * fv)),
                              [2000.0] * 2, [0.045] * 2, veps, shared_friction=False)
    rng = np.random.default_rng(1)

    def ref(t: float) -> tuple:
        w = 2 * math.pi * np.array([0.25, 0.3])
        a = np.array([0.5, 0.8])
        return a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)

    def accel(q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        f = fc * np.tanh(qd / veps) + fv * qd
        return np.linalg.solve(true.inertia(q), tau - true.coriolis(q, qd) @ qd
                               - true.gravity(q) - f)

    def control(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        # computed torque with the true model plus PD: any torque would do, it is measured
        qr, qdr, qddr = ref(t)
        return (true.inertia(q) @ (qddr + 400.0 * (qr - q) + 40.0 * (qdr - qd))
                + true.coriolis(q, qd) @ qd + true.gravity(q))

    q, qd = ref(0.0)[0], ref(0.0)[1]
    h, sub = DT / 4, 4
    for k in range(int(5.0 / DT)):
        for j in range(sub):       # the drive updates its torque every substep (0.5 ms)
            t = k * DT + j * h
            tau = control(t, q, qd)
            k1v, k1a = qd, accel(q, qd, tau)
            k2v, k2a = qd + h / 2 * k1a, accel(q + h / 2 * k1v, qd + h / 2 * k1a, tau)
            k3v, k3a = qd + h / 2 * k2a, accel(q + h / 2 * k2v, qd + h / 2 * k2a, tau)
            k4v, k4a = qd + h * k3a, accel(q + h * k3v, qd + h * k3a, tau)
            q = q + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            qd = qd + h / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        tau = control((k + 1) * DT, q, qd)     # the torque sensed at the sample instant
        ident.step((k + 1) * DT, q, qd, tau + 0.01 * rng.standard_normal(2), False)
    res = ident.identify()
    err = res.theta / theta_true - 1.0
    print(f'two_link: {res.summary()}; errors % {np.round(100 * err, 2)}')
    assert res.ok, res.reason
    assert abs(err[0]) <= 0.03
    assert np.all(np.abs(err[1:]) <= 0.15)


def test_set_model_is_bumpless() -> None:
    """A load change through set_model: the swap's interval uses one model at both ends, so no
    momentum jump (M_new - M_old) q' enters d; a naive swap kicks the estimate by it."""
    runs = {}
    for how in ('set_model', 'naive'):
        obs = MomentumObserver(SingleJoint(mass=1.8), ObserverParams(Ka=KA, Kb=KB))
        true = SingleJoint(mass=1.5)
        r = []
        for k in range(1500):
            t = k * DT
            q, qd = 0.3 * math.sin(2.0 * t), 0.6 * math.cos(2.0 * t)
            tau = true.link_inertia * (-1.2 * math.sin(2.0 * t)) + float(true.gravity(q))
            if k == 1000:
                if how == 'set_model':
                    obs.set_model(true)
                else:
                    obs.model = true
            r.append(obs.step(t, [q], [qd], [tau]).r[0])
        runs[how] = np.asarray(r)
    good, naive = runs['set_model'], runs['naive']
    before = good[999]
    lo, hi = min(before, 0.0) - 0.01, max(before, 0.0) + 0.01
    kick = float(np.max(np.abs(naive[1000:] - good[1000:])))
    print(f'r before the swap {before:.3f} Nm; set_model stays in [{good[1000:].min():.3f}, '
          f'{good[1000:].max():.3f}]; a naive swap deviates by {kick:.3f} Nm')
    assert np.all((good[1000:] >= lo) & (good[1000:] <= hi))   # no overshoot, no kick
    assert abs(good[-1]) < 1e-3                                # the true model: 0
    assert kick > 0.1


def test_smallest_accepted_bias_time_constant_delays_a_contact_by_at_most_the_limit() -> None:
    """still_medium's contact (10000 N/m approached at 0.01 rad/s, 6.25 Nm/s) at the
    controller scenarios' 0.08 Nm: the smallest bias_time_constant the check accepts for
    5 Nm/s delays the flag by at most bias_max_delay (15 ms) against no re-zero; the 0.01 s
    the issue measured never flags it."""
    from collab_joint_force.core.observer.limits import bias_reasons, bias_time_constant_min
    thr = 0.08
    tb_min = bias_time_constant_min(thr, 5.0, 0.015)
    assert bias_reasons(0.01, thr, 5.0, 0.015) and not bias_reasons(tb_min, thr, 5.0, 0.015)
    latency = {}
    for tb in (0.0, tb_min, 0.01):
        plant = FlexibleJointPlant(PlantConfig(), Surface(position=0.3, stiffness=10000.0,
                                                          length=0.25, side=1), None, seed=0)
        plant.reset(0.296)
        obs = MomentumObserver(SingleJoint(), ObserverParams(
            friction_fc=0.055, friction_fv=0.022, bias_time_constant=tb),
            ContactParams(threshold=thr))
        n = int(1.5 / DT)
        t, flag, tau = np.empty(n), np.zeros(n, dtype=bool), np.empty(n)
        for k in range(n):
            plant.step(DT, 0.296 + 0.01 * plant.t)
            m = plant.measure()
            res = obs.step(m.t, [m.position], [m.velocity], [m.effort])
            t[k], flag[k], tau[k] = m.t, res.contact[0], plant.truth().tau_ext
        latency[tb] = cm.detection_latency(t, tau, flag, thr, (0.2, 1.5))
    print(f'flag latency [ms] by bias_time_constant: '
          f'{ {round(k, 4): round(1e3 * v, 1) for k, v in latency.items()} }')
    assert latency[tb_min] - latency[0.0] <= 0.015
    assert math.isinf(latency[0.01])


def test_single_joint_fast_regressor_equals_the_generic_one() -> None:
    from collab_joint_force.core.observer.identification import Regressor
    model = SingleJoint(mass=1.7, inertia_extra=0.01)
    fast, generic = Regressor(model), Regressor(model)
    generic._single = None
    for q, qd, tau in ((0.3, 0.2, 3.0), (-1.0, -0.5, 1.0), (2.0, 0.0, -4.0)):
        a = fast.columns(np.array([q]), np.array([qd]), np.array([tau]))
        b = generic.columns(np.array([q]), np.array([qd]), np.array([tau]))
        np.testing.assert_allclose(a[0], b[0], atol=1e-15)
        np.testing.assert_allclose(a[1], b[1], atol=1e-15)


@pytest.mark.parametrize('rows', [1, 2])
def test_rls_equals_least_squares_and_forgets(rows: int) -> None:
    from collab_joint_force.core.observer.identification import RecursiveLeastSquares
    rng = np.random.default_rng(rows)
    theta = np.array([1.5, 0.05, 0.02])
    phi = rng.standard_normal((400, rows, 3))
    y = phi @ theta + 0.01 * rng.standard_normal((400, rows))
    rls = RecursiveLeastSquares(np.zeros(3), np.full(3, 1e8))
    for p, yy in zip(phi, y):
        rls.update(p, yy)
    batch = np.linalg.lstsq(phi.reshape(-1, 3), y.reshape(-1), rcond=None)[0]
    np.testing.assert_allclose(rls.theta, batch, atol=1e-6)
    # memory of 50 samples: follows a change of the parameters, bounded covariance
    new = theta * np.array([0.8, 1.5, 2.0])
    for p in rng.standard_normal((500, rows, 3)):
        rls.update(p, p @ new, math.exp(-1.0 / 50.0))
    np.testing.assert_allclose(rls.theta, new, atol=1e-3)   # old rows weigh e^-10
    assert np.trace(rls.P) <= rls.cov_max


def test_identify_refuses_what_the_model_cannot_explain() -> None:
    """A 0.2 Nm push oscillating at 1.3 Hz (below the threshold, so never flagged) during the
    window: the model cannot follow it, identify says so and applies nothing."""
    rig = Rig(theta=TRUE)
    rig.plant.set_disturbance({'type': 'sine', 'amplitude': 0.2, 'freq_hz': 1.3})
    rig.run(5.0, sweep)
    res = rig.ident.identify(max_rms=0.05)
    print(res.reason)
    assert not res.ok and 'unexplained (limit 0.05 Nm): a contact in the window?' in res.reason
    assert res.rms_after > 0.1
