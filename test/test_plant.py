"""Tests of the flexible-joint plant and its environment (core.plant, core.environment).

Tolerances are stated at each assertion; defaults: K_t = 1e4 Nm/rad, 19-bit link encoder, so the
dual-encoder torque has a step of K_t 2 pi / 2^19 = 0.12 Nm (rounding error <= 0.06 Nm).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from collab_joint_force.core.dynamics import GRAVITY, SingleJoint, stiffness_to_joint
from collab_joint_force.core.sim.environment import Disturbance, Surface
from collab_joint_force.core.sim.plant import (check_params, FlexibleJointPlant,
                                               max_contact_stiffness, PlantConfig)

DT = 0.002  # the bridge's period
CFG = PlantConfig()
MGL = CFG.link_mass * GRAVITY * CFG.link_length
KT = CFG.transmission_stiffness
LINK_STEP = 2.0 * math.pi / 2 ** CFG.link_encoder_bits
MOTOR_STEP = 2.0 * math.pi / (2 ** CFG.motor_encoder_bits * CFG.gear_ratio)
TORQUE_QUANT = 0.5 * KT * (LINK_STEP + MOTOR_STEP)  # worst-case rounding of K_t (th_e - q_e)
NO_FRICTION = dict(motor_coulomb=0.0, link_coulomb=0.0, motor_viscous=0.0, link_viscous=0.0)
IDEAL_SENSORS = dict(motor_encoder_bits=0, link_encoder_bits=0, effort_noise_std=0.0)


def run(plant: FlexibleJointPlant, seconds: float, q_cmd: float, field: str = 'q') -> np.ndarray:
    out = []
    for _ in range(int(round(seconds / DT))):
        plant.step(DT, q_cmd)
        out.append(getattr(plant.truth(), field))
    return np.array(out)


def energy(plant: FlexibleJointPlant, length: float = 0.25) -> float:
    """Kinetic + transmission + gravity + contact potential [J] from the ground truth."""
    tr, c = plant.truth(), plant.config
    b, m = c.motor_inertia * c.gear_ratio ** 2, SingleJoint().link_inertia
    e = 0.5 * (b * tr.theta_d ** 2 + m * tr.qd ** 2 + KT * (tr.theta - tr.q) ** 2)
    e += MGL * math.sin(tr.q)
    if tr.in_contact:
        e += 0.5 * stiffness_to_joint(tr.kv, length) * tr.penetration ** 2
    return e


def state(plant: FlexibleJointPlant) -> tuple:
    return dataclasses.astuple(plant.truth()) + dataclasses.astuple(plant.measure())


@pytest.mark.parametrize('q0', [0.0, 0.6, -1.0])
def test_static_equilibrium_under_gravity(q0: float) -> None:
    p = FlexibleJointPlant(seed=3)
    p.reset(q0)
    g = MGL * math.cos(q0)
    assert SingleJoint().gravity(np.array([q0]))[0] == pytest.approx(g)
    q, eff = [], []
    for _ in range(500):  # 1 s holding q0
        p.step(DT, q0)
        q.append(p.truth().q)
        eff.append(p.measure().effort)
    q, eff = np.array(q), np.array(eff)
    # link at q0 within two link-encoder counts (the integral acts on the quantized link angle)
    assert np.max(np.abs(q - q0)) < 2 * LINK_STEP
    # true joint torque = G(q0) within 1 mNm
    assert p.truth().tau_j == pytest.approx(g, abs=1e-3)
    # measured: the servo dithers the link by one count, so K_t (th_e - q_e) is off by up to one
    # link count (0.12 Nm) + rounding; mean within one count, every sample within that + 5 sigma
    assert abs(eff.mean() - g) < KT * LINK_STEP
    assert np.max(np.abs(eff - g)) < KT * LINK_STEP + TORQUE_QUANT + 5 * CFG.effort_noise_std


def test_effort_noise_and_bias() -> None:
    sigma, bias = 0.05, 0.2
    p = FlexibleJointPlant(PlantConfig(effort_noise_std=sigma, effort_bias=bias,
                                       motor_encoder_bits=0, link_encoder_bits=0), seed=1)
    p.reset(0.3)
    eff = np.array([(p.step(DT, 0.3), p.measure().effort)[1] for _ in range(2000)])
    assert eff.mean() == pytest.approx(MGL * math.cos(0.3) + bias, abs=4 * sigma / math.sqrt(2000))
    assert eff.std() == pytest.approx(sigma, rel=0.1)


def test_reset_inside_surface_is_an_equilibrium() -> None:
    s = Surface(position=0.05, stiffness=10000.0, length=0.25)
    p = FlexibleJointPlant(PlantConfig(effort_noise_std=0.0), surface=s)
    p.reset(0.054)
    f = stiffness_to_joint(10000.0, 0.25) * 0.004
    q = run(p, 0.5, 0.054)
    assert np.max(np.abs(q - 0.054)) < 2 * LINK_STEP
    assert p.truth().contact_force == pytest.approx(f, rel=0.01)
    assert p.truth().tau_j == pytest.approx(MGL * math.cos(0.054) + f, abs=0.02)


def test_free_swing_period_matches_two_mass_pendulum() -> None:
    cfg = PlantConfig(servo_enabled=False, **NO_FRICTION)
    p = FlexibleJointPlant(cfg)
    p.reset(-math.pi / 2 + 0.02)  # 0.02 rad above hanging down: small-angle pendulum
    x = run(p, 6.0, 0.0) + math.pi / 2
    t = DT * np.arange(1, x.size + 1)
    i = np.where((x[:-1] < 0.0) & (x[1:] >= 0.0))[0]
    crossings = t[i] + DT * (-x[i]) / (x[i + 1] - x[i])
    periods = np.diff(crossings)
    b, m = cfg.motor_inertia * cfg.gear_ratio ** 2, SingleJoint().link_inertia
    k = np.array([[KT, -KT], [-KT, KT + MGL]])
    w_slow = math.sqrt(min(np.linalg.eigvals(np.diag([1 / b, 1 / m]) @ k).real))
    assert len(periods) >= 2
    # theory: slow mode of the linearized motor + spring + link pendulum (~ rigid B + M)
    np.testing.assert_allclose(periods, 2 * math.pi / w_slow, rtol=1e-3)
    assert 2 * math.pi / w_slow == pytest.approx(2 * math.pi * math.sqrt((b + m) / MGL),
                                                 rel=1e-3)


def _gain_phase(cfg: PlantConfig, f: float, amp: float = 1e-3) -> tuple[float, float]:
    p, dt = FlexibleJointPlant(cfg), 0.0005
    t = dt * np.arange(1, int(2.0 / dt) + 1)
    y = []
    for tk in t:
        p.step(dt, amp * math.sin(2 * math.pi * f * tk))
        y.append(p.truth().q)
    keep = t > 1.0  # skip the transient
    e = np.exp(-2j * math.pi * f * t[keep])
    ratio = np.mean(np.array(y)[keep] * e) / np.mean(amp * np.sin(2 * math.pi * f * t[keep]) * e)
    return abs(ratio), math.degrees(np.angle(ratio))


@pytest.mark.parametrize('bw', [20.0, 30.0])
def test_servo_bandwidth_is_minus_3db(bw: float) -> None:
    cfg = PlantConfig(servo_bandwidth_hz=bw, **NO_FRICTION, **IDEAL_SENSORS)
    g, ph = _gain_phase(cfg, bw)
    assert g == pytest.approx(1 / math.sqrt(2), abs=0.04)   # -3 dB +- 0.5 dB
    assert ph == pytest.approx(-5 * math.degrees(math.atan(math.sqrt(2 ** 0.2 - 1))), abs=10)
    assert _gain_phase(cfg, bw / 5)[0] == pytest.approx(1.0, abs=0.05)
    assert _gain_phase(cfg, 2 * bw)[0] < 0.35                # 5th-order roll-off
    # realistic defaults (friction, quantization): within 1.5 dB of -3 dB
    g_real = _gain_phase(PlantConfig(servo_bandwidth_hz=bw), bw)[0]
    assert 0.6 < g_real < 0.84


def test_servo_step_rise_time() -> None:
    cfg = PlantConfig(**NO_FRICTION, **IDEAL_SENSORS)
    p, dt, amp = FlexibleJointPlant(cfg), 0.0005, 1e-3
    y = []
    for _ in range(400):
        p.step(dt, amp)
        y.append(p.truth().q)
    y, t = np.array(y), dt * np.arange(1, 401)
    rise = t[np.argmax(y >= 0.9 * amp)] - t[np.argmax(y >= 0.1 * amp)]
    # (w_r / (s + w_r))^5: 10-90 % rise 5.561 / w_r, w_r = 2 pi f_bw / sqrt(2^(1/5) - 1)
    w_r = 2 * math.pi * cfg.servo_bandwidth_hz / math.sqrt(2 ** 0.2 - 1)
    assert rise == pytest.approx(5.561 / w_r, rel=0.1)
    assert y.max() < 1.05 * amp                   # overshoot < 5 %
    assert y[-1] == pytest.approx(amp, rel=0.01)  # settled after 0.2 s


@pytest.mark.parametrize('kv', [2000.0, 10000.0, 100000.0])
@pytest.mark.parametrize('side', [1, -1])
def test_contact_force_is_stiffness_times_penetration_at_rest(kv: float, side: int) -> None:
    qe, depth = 0.05 * side, 0.004
    s = Surface(position=qe, stiffness=kv, damping=20.0, length=0.25, side=side)
    p = FlexibleJointPlant(PlantConfig(effort_noise_std=0.0), surface=s)
    p.reset(qe - 0.01 * side)  # start 10 mrad outside, then press in
    q_cmd = qe + side * depth
    run(p, 1.5, q_cmd)
    tr, k = p.truth(), stiffness_to_joint(kv, 0.25)
    assert tr.in_contact and abs(tr.qd) < 1e-4  # rad/s: at rest up to the quantization dither
    assert tr.contact_force == pytest.approx(k * tr.penetration, rel=1e-4)   # damping ~ 0 at rest
    assert tr.penetration == pytest.approx(depth, abs=2 * LINK_STEP)        # servo stiff at DC
    assert tr.tau_ext == pytest.approx(-side * tr.contact_force, abs=1e-12)
    assert tr.kv == kv
    # the measured joint torque carries gravity plus the contact reaction
    g = MGL * math.cos(tr.q)
    assert p.measure().effort == pytest.approx(g + side * tr.contact_force, abs=TORQUE_QUANT)


def test_surface_never_pulls_and_converts_units() -> None:
    s = Surface(position=0.1, stiffness=8000.0, damping=100.0, length=0.3, side=1)
    assert s.contact(0.0, 0.09, 0.0).force == 0.0           # gap
    c = s.contact(0.0, 0.11, 0.0)
    assert c.force == pytest.approx(8000.0 * 0.09 * 0.01) and c.tau_ext == -c.force
    assert c.penetration == pytest.approx(0.01) and c.in_contact
    assert s.contact(0.0, 0.101, -10.0).force == 0.0        # leaving fast: clipped, no pull
    assert s.contact(0.0, 0.101, 0.2).force == pytest.approx(8000 * 0.09 * 0.001 + 9.0 * 0.2)
    down = Surface(position=-0.1, stiffness=8000.0, length=0.3, side=-1)
    assert down.contact(0.0, -0.11, 0.0).tau_ext == pytest.approx(8000.0 * 0.09 * 0.01)
    moving = Surface(position={'type': 'ramp', 'slope': 0.1}, stiffness={'type': 'paper_eq16'})
    assert moving.joint_params(2.5)[:3] == pytest.approx((0.25, 0.1, 8000.0 * 0.0625))
    with pytest.raises(ValueError, match='side'):
        Surface(side=0)
    with pytest.raises(ValueError, match='unknown key'):
        Surface.from_spec({'stiffnes': 1.0})


def test_energy_conserved_in_free_motion_with_bounces() -> None:
    cfg = PlantConfig(servo_enabled=False, transmission_damping=0.0, **NO_FRICTION)
    s = Surface(position=-0.3, stiffness=1e5, damping=0.0, side=-1)
    p = FlexibleJointPlant(cfg, surface=s)
    p.reset(0.0)  # released from rest: falls 0.3 rad, bounces on the surface
    e0, e, bounces, was_in = energy(p), [], 0, False
    for _ in range(1500):
        p.step(DT, 0.0)
        e.append(energy(p))
        bounces += p.truth().in_contact and not was_in
        was_in = p.truth().in_contact
    assert bounces >= 4
    # exchanged energy ~ m g L sin(0.3) = 1.09 J; drift bounded by 1 mJ over 3 s
    assert np.max(np.abs(np.array(e) - e0)) < 1e-3
    free = FlexibleJointPlant(cfg)
    free.reset(0.0)
    e0 = energy(free)
    drift = max(abs((free.step(DT, 0.0), energy(free))[1] - e0) for _ in range(1000))
    assert drift < 1e-6  # J, smooth swing without contact


def test_energy_non_increasing_with_damping() -> None:
    cfg = PlantConfig(servo_enabled=False)  # default friction and transmission damping
    s = Surface(position=-0.3, stiffness=1e5, damping=30.0, side=-1)
    p = FlexibleJointPlant(cfg, surface=s)
    e = [energy(p)]
    for _ in range(1500):
        p.step(DT, 0.0)
        e.append(energy(p))
    assert np.max(np.diff(e)) < 1e-9  # J per 2 ms step (round-off)
    assert e[-1] < e[0] - 0.5


def test_determinism_same_seed_same_measurements() -> None:
    def trace(seed: int) -> list:
        s = Surface(position=0.05, stiffness={'type': 'paper_eq16'}, damping=10.0)
        p = FlexibleJointPlant(surface=s, disturbance={'type': 'paper_eq15'}, seed=seed)
        out = []
        for k in range(300):
            p.step(DT, 0.06 * math.sin(0.01 * k))
            out.append(dataclasses.astuple(p.measure()))
        return out

    a = trace(7)
    assert a == trace(7)
    assert a != trace(8)
    p = FlexibleJointPlant(seed=7)
    first = [(p.step(DT, 0.1), p.measure())[1] for _ in range(50)]
    p.reset(0.0)  # re-seeds
    assert first == [(p.step(DT, 0.1), p.measure())[1] for _ in range(50)]


def test_motor_current_effort_shows_friction() -> None:
    base = dict(IDEAL_SENSORS)
    pj = FlexibleJointPlant(PlantConfig(**base))
    pm = FlexibleJointPlant(PlantConfig(effort_source='motor_current', **base))
    diff, speed = [], 0.5  # rad/s, constant-velocity move
    for k in range(1, 600):
        q_cmd = speed * DT * k
        pj.step(DT, q_cmd)
        pm.step(DT, q_cmd)
        if k > 300:
            diff.append(pm.measure().effort - pj.measure().effort)
    assert pj.truth() == pm.truth()  # the effort source does not change the dynamics
    fric = CFG.motor_coulomb * math.tanh(speed / CFG.friction_smoothing) + \
        CFG.motor_viscous * speed
    # tau_m - K_t (th - q) = friction + B th'' + D_t (th' - q'): the last two ~ 0 here
    assert np.mean(diff) == pytest.approx(fric, abs=0.02)
    # the joint torque itself carries gravity + link-side friction only
    link_fric = CFG.link_coulomb * math.tanh(speed / CFG.friction_smoothing) + \
        CFG.link_viscous * speed
    assert pj.measure().effort == pytest.approx(MGL * math.cos(pj.truth().q) + link_fric,
                                                abs=0.01)


def test_position_quantization_steps() -> None:
    p = FlexibleJointPlant()
    pos, mot = [], []
    for k in range(400):
        p.step(DT, 1e-3 * k / 400)  # slow 1 mrad sweep
        pos.append(p.measure().position)
        mot.append(p.measure().motor_position)
    counts, mcounts = np.array(pos) / LINK_STEP, np.array(mot) / MOTOR_STEP
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    np.testing.assert_allclose(mcounts, np.round(mcounts), atol=1e-6)
    steps = np.abs(np.diff(pos))
    assert steps[steps > 0].min() == pytest.approx(LINK_STEP, rel=1e-6)
    assert abs(p.measure().position - p.truth().q) <= 0.5 * LINK_STEP + 1e-15
    exact = FlexibleJointPlant(PlantConfig(link_encoder_bits=0))
    exact.step(DT, 1e-4)
    assert exact.measure().position == exact.truth().q


def test_bad_inputs_leave_state_finite_and_unchanged() -> None:
    p = FlexibleJointPlant()
    for _ in range(10):
        p.step(DT, 0.05)
    before = state(p)
    for dt in (0.0, -DT, float('nan'), float('inf')):
        p.step(dt, 0.1)
        assert state(p) == before
    assert p.rejected_inputs == 4
    twin = FlexibleJointPlant()
    for _ in range(10):
        twin.step(DT, 0.05)
    p.step(DT, float('nan'))   # held: same as commanding the last valid value
    twin.step(DT, 0.05)
    assert state(p) == state(twin)
    before, n = state(p), p.rejected_inputs
    p.step(DT, 1e300)           # overflows the reference model: step dropped, command reverted
    assert state(p) == before and p.rejected_inputs > n
    tr = p.truth()
    assert all(map(math.isfinite, (tr.q, tr.qd, tr.theta, tr.theta_d, tr.tau_j, tr.tau_m)))
    p.step(DT, 0.05)
    twin.step(DT, 0.05)
    assert state(p) == state(twin)


def test_time_bookkeeping() -> None:
    p = FlexibleJointPlant()
    for _ in range(1000):
        p.step(DT, 0.0)
    assert p.t == pytest.approx(2.0, abs=1e-9)
    for _ in range(7):
        p.step(0.0013, 0.0)   # not a multiple of the servo period
    assert p.t == pytest.approx(2.0091, abs=1e-9) and p.measure().t == p.t


def test_disturbance_enters_tau_ext_with_sign() -> None:
    p = FlexibleJointPlant(PlantConfig(effort_noise_std=0.0), disturbance=Disturbance(
        {'type': 'paper_eq15'}))
    run(p, 1.5, 0.0)  # t = 1.5 s: d = +3 Nm (pushes in +q); the servo holds q = 0
    tr = p.truth()
    assert tr.disturbance == 3.0 and tr.tau_ext == 3.0
    assert p.measure().effort == pytest.approx(MGL - 3.0, abs=TORQUE_QUANT + 0.01)
    p.set_disturbance(None)
    assert p.truth().tau_ext == 0.0


def test_check_params_rejects_too_stiff_contact_with_reason() -> None:
    assert check_params(CFG) == []
    kmax = max_contact_stiffness(CFG, 0.25)
    assert 1e6 < kmax < 1e8  # N/m
    assert check_params(CFG, Surface(stiffness=0.99 * kmax)) == []
    reasons = check_params(CFG, Surface(stiffness=1.5 * kmax))
    assert len(reasons) == 1 and 'too stiff' in reasons[0]
    assert 'substeps_per_servo >=' in reasons[0]
    with pytest.raises(ValueError, match='too stiff'):
        FlexibleJointPlant(surface=Surface(stiffness=1.5 * kmax))
    p = FlexibleJointPlant(surface=Surface(stiffness=1e4))
    with pytest.raises(ValueError, match='too stiff'):
        p.set_surface(Surface(stiffness={'type': 'steps', 'times': [1.0],
                                         'values': [1.5 * kmax], 'initial': 1e4}))
    assert p.truth().kv == 1e4  # old surface kept
    finer = dataclasses.replace(CFG, substeps_per_servo=4)
    assert check_params(finer, Surface(stiffness=1.5 * kmax)) == []
    assert check_params(CFG, Surface(stiffness={'type': 'ramp', 'slope': 1.0}))


@pytest.mark.parametrize('change, words', [
    ({'link_mass': float('nan')}, 'link_mass'),
    ({'link_mass': -1.0}, 'link_mass must be > 0'),
    ({'effort_source': 'torque'}, 'effort_source'),
    ({'link_encoder_bits': 5}, 'link_encoder_bits'),
    ({'servo_bandwidth_hz': 500.0}, 'too high'),
    ({'velocity_cutoff_hz': 3000.0}, 'Nyquist'),
    ({'servo_integral_ratio': 2.5}, 'Routh'),
    ({'substeps_per_servo': 0}, 'substeps_per_servo'),
    ({'gravity': 1}, 'gravity'),
])
def test_check_params_rejects_bad_values(change: dict, words: str) -> None:
    reasons = check_params(dataclasses.replace(CFG, **change))
    assert reasons and any(words in r for r in reasons), reasons
    with pytest.raises(ValueError, match='rejected'):
        FlexibleJointPlant(dataclasses.replace(CFG, **change))


def test_set_config_keeps_state() -> None:
    p = FlexibleJointPlant()
    run(p, 0.2, 0.1)
    before = p.truth()
    p.set_config(dataclasses.replace(CFG, effort_noise_std=0.0, servo_bandwidth_hz=25.0))
    assert p.truth() == before
    q = run(p, 0.5, 0.1)
    assert abs(q[-1] - 0.1) < 2 * LINK_STEP
    with pytest.raises(ValueError):
        p.set_config(dataclasses.replace(CFG, tau_max=-1.0))
    assert p.config.servo_bandwidth_hz == 25.0
