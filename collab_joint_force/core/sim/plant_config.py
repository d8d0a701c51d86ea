"""Parameters, checks and readings of the simulated joint (:mod:`.plant` has the equations).

:class:`PlantConfig` (every parameter, SI units), :func:`check_params` (what is accepted and,
if not, why), :func:`servo_gains`, :func:`max_eigenvalue` and :func:`max_contact_stiffness`
(the RK4 stability bound ``h |lambda|_max <= STABILITY_BOUND``), and what a step latches:
:class:`Measurement` (the drive's readings) and :class:`GroundTruth` (the simulation's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from collab_joint_force.core.dynamics import GRAVITY, SingleJoint, stiffness_to_joint
from .environment import as_surface

STABILITY_BOUND = 0.5  # max h |lambda|: RK4 is stable to ~2.6, 0.5 keeps it accurate
EFFORT_SOURCES = ('joint_torque', 'motor_current')
_REF_3DB = math.sqrt(2.0 ** 0.2 - 1.0)  # -3 dB of (w_r / (s + w_r))^5, in units of w_r


@dataclass(frozen=True)
class PlantConfig:
    """Parameters; torques, inertias and friction are link side unless named motor shaft."""

    link_mass: float = 1.5                # kg, point load (paper Table 1)
    link_length: float = 0.25             # m
    link_inertia_extra: float = 0.0       # kg m^2
    gravity: bool = True
    gear_ratio: float = 100.0             # harmonic drive ratio N
    motor_inertia: float = 2.0e-5         # kg m^2 at the motor shaft (rotor + wave generator)
    transmission_stiffness: float = 1.0e4  # K_t Nm/rad
    transmission_damping: float = 3.0     # D_t Nm s/rad
    motor_coulomb: float = 0.5            # Nm
    motor_viscous: float = 0.3            # Nm s/rad
    link_coulomb: float = 0.05            # Nm
    link_viscous: float = 0.02            # Nm s/rad
    friction_smoothing: float = 2.0e-3    # v_s rad/s in tanh(v / v_s)
    tau_max: float = 40.0                 # Nm, motor torque limit at the link side
    servo_enabled: bool = True            # False: torque off, tau_m = 0
    servo_rate_hz: float = 4000.0
    servo_bandwidth_hz: float = 20.0      # -3 dB of q / q_cmd
    servo_damping_ratio: float = 1.0
    servo_integral_ratio: float = 0.15    # K_i = ratio w_n K_p; < 2 zeta (Routh)
    servo_gravity_comp: bool = True
    servo_feedforward: bool = True
    motor_encoder_bits: int = 17
    link_encoder_bits: int = 21           # 19 bits x K_t 1e4 = 0.12 Nm torque steps; 21: 0.03
    motor_velocity_cutoff_hz: float = 1000.0  # servo's motor velocity filter
    velocity_cutoff_hz: float = 200.0     # published link velocity filter
    effort_source: str = 'joint_torque'
    effort_noise_std: float = 0.01        # Nm
    effort_bias: float = 0.0              # Nm
    substeps_per_servo: int = 1

    def link_model(self) -> SingleJoint:
        return SingleJoint(self.link_mass, self.link_length, self.link_inertia_extra,
                           self.gravity)


@dataclass(frozen=True)
class ServoGains:
    kp: float       # Nm/rad
    kd: float       # Nm s/rad
    ki: float       # Nm/(rad s)
    omega_n: float  # rad/s, PD design
    omega_r: float  # rad/s, reference model


@dataclass(frozen=True)
class Measurement:
    """Published: t [s], position q_enc [rad], velocity [rad/s], effort [Nm]; also
    motor_position theta_enc [rad, link side], motor_velocity [rad/s], motor_torque [Nm]."""

    t: float
    position: float
    velocity: float
    effort: float
    motor_position: float
    motor_velocity: float
    motor_torque: float


@dataclass(frozen=True)
class GroundTruth:
    """Exact state: angles rad, velocities rad/s, torques Nm, kv N/m (nan/0 without surface)."""

    t: float
    q: float
    qd: float
    theta: float
    theta_d: float
    tau_j: float
    tau_m: float
    tau_ext: float
    contact_force: float
    penetration: float
    in_contact: bool
    qe: float
    kv: float
    disturbance: float


def servo_gains(cfg: PlantConfig) -> ServoGains:
    """Servo gains from the bandwidth (module docstring)."""
    z = cfg.servo_damping_ratio
    a = 1.0 - 2.0 * z * z
    w_bw = 2.0 * math.pi * cfg.servo_bandwidth_hz
    wn = w_bw / math.sqrt(a + math.sqrt(a * a + 1.0))
    j = cfg.motor_inertia * cfg.gear_ratio ** 2 + cfg.link_model().link_inertia
    kp = j * wn * wn
    return ServoGains(kp, 2.0 * z * j * wn, cfg.servo_integral_ratio * wn * kp, wn,
                      w_bw / _REF_3DB)


def max_eigenvalue(cfg: PlantConfig, k_contact: float = 0.0, d_contact: float = 0.0) -> float:
    """|lambda|_max [1/s] of the linearized plant, contact K [Nm/rad] and Dj [Nm s/rad]."""
    b = cfg.motor_inertia * cfg.gear_ratio ** 2
    m = cfg.link_model().link_inertia
    kt, dt, vs = cfg.transmission_stiffness, cfg.transmission_damping, cfg.friction_smoothing
    mgl = cfg.link_mass * GRAVITY * cfg.link_length if cfg.gravity else 0.0
    k = np.array([[kt, -kt], [-kt, kt + k_contact + mgl]])
    c = np.array([[dt + cfg.motor_viscous + cfg.motor_coulomb / vs, -dt],
                  [-dt, dt + d_contact + cfg.link_viscous + cfg.link_coulomb / vs]])
    minv = np.diag([1.0 / b, 1.0 / m])
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ k, -minv @ c]])
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def max_contact_stiffness(cfg: PlantConfig, length: float = 0.25, damping: float = 0.0) -> float:
    """Largest surface stiffness Kv [N/m] at lever ``length`` [m] that check_params accepts."""
    h = 1.0 / (cfg.servo_rate_hz * cfg.substeps_per_servo)
    dj = damping * length ** 2

    def ok(kv: float) -> bool:
        return h * max_eigenvalue(cfg, stiffness_to_joint(kv, length), dj) <= STABILITY_BOUND

    lo, hi = 0.0, 1e12  # bisection, 2^-80 resolution
    for _ in range(80 if ok(0.0) else 0):
        lo, hi = (0.5 * (lo + hi), hi) if ok(0.5 * (lo + hi)) else (lo, 0.5 * (lo + hi))
    return lo


_POSITIVE = ('link_mass', 'link_length', 'gear_ratio', 'motor_inertia', 'transmission_stiffness',
             'friction_smoothing', 'tau_max', 'servo_rate_hz', 'servo_bandwidth_hz',
             'servo_damping_ratio', 'motor_velocity_cutoff_hz', 'velocity_cutoff_hz')
_NONNEG = ('link_inertia_extra', 'transmission_damping', 'motor_coulomb', 'motor_viscous',
           'link_coulomb', 'link_viscous', 'servo_integral_ratio', 'effort_noise_std')
_KINDS = {'bool': (bool,), 'int': (int,), 'float': (int, float), 'str': (str,)}


def check_params(cfg: PlantConfig, surface: Any = None) -> list[str]:
    """Human-readable reasons why ``cfg`` (with ``surface``) is rejected; [] if accepted."""
    surface = as_surface(surface)
    bad: list[str] = []
    for f in fields(cfg):
        v, kinds = getattr(cfg, f.name), _KINDS[str(f.type)]
        if (isinstance(v, bool) and bool not in kinds) or not isinstance(v, kinds) or (
                isinstance(v, float) and not math.isfinite(v)):
            bad.append(f'{f.name} must be a (finite) {f.type}, got {v!r}')
    if bad:
        return bad
    bad += [f'{n} must be > 0, got {getattr(cfg, n)}' for n in _POSITIVE if getattr(cfg, n) <= 0]
    bad += [f'{n} must be >= 0, got {getattr(cfg, n)}' for n in _NONNEG if getattr(cfg, n) < 0]
    if cfg.gear_ratio < 1.0:
        bad.append(f'gear_ratio must be >= 1, got {cfg.gear_ratio}')
    for n in ('motor_encoder_bits', 'link_encoder_bits'):
        if getattr(cfg, n) != 0 and not 8 <= getattr(cfg, n) <= 32:
            bad.append(f'{n} must be 0 (exact) or in [8, 32], got {getattr(cfg, n)}')
    if not 1 <= cfg.substeps_per_servo <= 100:
        bad.append(f'substeps_per_servo must be in [1, 100], got {cfg.substeps_per_servo}')
    if cfg.effort_source not in EFFORT_SOURCES:
        bad.append(f'effort_source must be one of {EFFORT_SOURCES}, got {cfg.effort_source!r}')
    if bad:
        return bad
    ts = 1.0 / cfg.servo_rate_hz
    for n in ('motor_velocity_cutoff_hz', 'velocity_cutoff_hz'):
        if getattr(cfg, n) >= 0.5 * cfg.servo_rate_hz:
            bad.append(f'{n} {getattr(cfg, n)} Hz must be below the servo Nyquist '
                       f'{0.5 * cfg.servo_rate_hz} Hz')
    g = servo_gains(cfg)
    if max(g.omega_n, g.omega_r) * ts > 0.3:
        bad.append(f'servo_bandwidth_hz {cfg.servo_bandwidth_hz} too high for servo_rate_hz '
                   f'{cfg.servo_rate_hz}: w T_s = {max(g.omega_n, g.omega_r) * ts:.3f} > 0.3')
    b = cfg.motor_inertia * cfg.gear_ratio ** 2
    if g.kd * ts / b > 1.0:
        bad.append(f'servo derivative gain too high for the motor inertia: K_d T_s / B = '
                   f'{g.kd * ts / b:.2f} > 1 (lower servo_bandwidth_hz or raise servo_rate_hz)')
    if cfg.servo_integral_ratio >= 2.0 * cfg.servo_damping_ratio:
        bad.append(f'servo_integral_ratio {cfg.servo_integral_ratio} must be < 2 '
                   f'servo_damping_ratio = {2.0 * cfg.servo_damping_ratio} (Routh)')
    kc = surface.k_joint_max if surface is not None else 0.0
    if not math.isfinite(kc):
        return bad + ['surface stiffness profile is unbounded']
    h = ts / cfg.substeps_per_servo
    lam = max_eigenvalue(cfg, kc, surface.d_joint if surface is not None else 0.0)
    if h * lam > STABILITY_BOUND:
        need = math.ceil(cfg.substeps_per_servo * h * lam / STABILITY_BOUND)
        what = (f'contact up to {surface.kv_max:.4g} N/m = {kc:.4g} Nm/rad, damping '
                f'{surface.damping:.4g} N s/m' if surface is not None else 'no contact')
        bad.append(f'too stiff for the integration substep h = {h:.3g} s: h |lambda|max = '
                   f'{h * lam:.3f} > {STABILITY_BOUND} (|lambda|max = {lam:.4g} 1/s; {what}; '
                   f'K_t {cfg.transmission_stiffness:.4g} Nm/rad); use substeps_per_servo >= '
                   f'{need} or a softer contact')
    return bad


def torque_resolution(cfg: PlantConfig) -> float:
    """Step of the effort reading [Nm]: for ``joint_torque`` one count of the coarser encoder
    across the transmission, ``K_t max(2 pi / 2^bits_link, 2 pi / (2^bits_motor N))`` (0 bits
    = exact); ``motor_current`` is simulated without quantization (0: only its noise)."""
    if cfg.effort_source != 'joint_torque':
        return 0.0
    steps = [2.0 * math.pi / 2 ** cfg.link_encoder_bits if cfg.link_encoder_bits else 0.0,
             2.0 * math.pi / (2 ** cfg.motor_encoder_bits * cfg.gear_ratio)
             if cfg.motor_encoder_bits else 0.0]
    return cfg.transmission_stiffness * max(steps)
