"""One flexible collaborative joint (Spong dual-mass, paper Fig. 1) with its drive and sensors.

Link-side coordinates (motor angle divided by the gear ratio ``N``):

    motor:  B theta'' + tau_j + tau_fm(theta') = tau_m
    link:   M q'' + G(q) + tau_fl(q') = tau_j + tau_ext
    tau_j = K_t (theta - q) + D_t (theta' - q')
    tau_f(v) = c v + F_c tanh(v / v_s)                     (viscous + smooth Coulomb)
    B = J_rotor N^2;  M, G from dynamics.SingleJoint (G = m g L cos q, q = 0 horizontal)
    tau_ext = -side F_contact + d(t)                       (environment.Surface, Disturbance)

Drive position servo at ``servo_rate_hz`` (period T_s; output held between ticks, saturated at
``tau_max``). A reference model (s + w_r)^5 q_m = w_r^5 q_cmd (semi-implicit Euler at T_s),
w_r = 2 pi f_bw / sqrt(2^(1/5) - 1), puts the -3 dB point of q/q_cmd at ``servo_bandwidth_hz``
(5th order: q_m'''' is continuous, so the 2 ms command staircase does not kick tau_m). The link
angle is a flat output of the joint, hence the feedforward (D_t, friction unmodelled;
g_c = G(q_m) if ``servo_gravity_comp`` else 0; ``servo_feedforward=False``: tau_jd = g_c,
u_ff = g_c, theta_ref' = q_m'):

    tau_jd = M q_m'' + g_c,  theta_ref = q_m + tau_jd / K_t,  u_ff = B theta_ref'' + tau_jd
    tau_m = sat(u_ff + K_p (theta_ref - theta_enc) + K_d (theta_ref' - w_enc) + I)
    I += K_i (q_m - q_enc) T_s, |I| <= tau_max (1 + K_p / K_t), frozen while tau_m saturates
    K_p = J w_n^2, K_d = 2 zeta J w_n, K_i = servo_integral_ratio w_n K_p, J = B + M,
    w_n = 2 pi f_bw / sqrt(1 - 2 zeta^2 + sqrt((1 - 2 zeta^2)^2 + 1))

Nominally q = q_m. The collocated PD on the motor encoder (passive for any K_t) and the integral
on the link encoder reject loads (friction, contact, model error) like a rigid I-PD,
s^3 + 2 zeta s^2 + s + ratio in units of w_n (ratio 0.15: real poles near -w_n/3, -4 w_n/3):
infinitely stiff at DC, so a position-based force controller can push through it.

Sensors: encoder steps 2 pi / (2^bits N) rad (motor, on the shaft) and 2 pi / 2^bits rad (link),
bits = 0 exact. Velocities: backward difference of an encoder at each servo tick, low-passed by
v_f += a (v_raw - v_f), a = 1 - exp(-2 pi f_c T_s). Each ``step`` ends by latching position
q_enc, velocity (link, filtered) and effort: K_t (theta_enc - q_enc) ('joint_torque') or tau_m
averaged over the step ('motor_current': the drive's current reading over the bus period), plus
bias and one draw of a seeded ``np.random.Generator`` per step (runs repeat exactly).

Integration: RK4 at h = T_s / substeps_per_servo; tau_m and the environment (qe, qe', K, Dj, d)
held at substep start, qe moved linearly within. Accepted iff h |lambda|_max <= STABILITY_BOUND,
lambda the eigenvalues of the plant linearized with the stiffest contact and the friction slopes
F_c / v_s (:func:`check_params` says why not; :func:`max_contact_stiffness`: ~5.8e6 N/m at
0.25 m with the defaults, growing ~ substeps^2).
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from collab_joint_force.core.dynamics import GRAVITY
from .environment import as_disturbance, as_surface, Surface
from .plant_config import (EFFORT_SOURCES, GroundTruth, max_contact_stiffness, max_eigenvalue,
                           Measurement, PlantConfig, ServoGains, servo_gains, STABILITY_BOUND,
                           check_params)

__all__ = ['EFFORT_SOURCES', 'FlexibleJointPlant', 'GroundTruth', 'Measurement', 'PlantConfig',
           'STABILITY_BOUND', 'ServoGains', 'check_params', 'max_contact_stiffness',
           'max_eigenvalue', 'servo_gains']

_TOL = 1e-9  # s, time comparisons


def _quant(x: float, d: float) -> float:
    return math.floor(x / d + 0.5) * d if d > 0.0 else x


class FlexibleJointPlant:
    """The simulated joint. ``step(dt, q_cmd)`` advances time; ``measure()``/``truth()`` read.

    ``surface``: Surface, surface spec dict or None; ``disturbance``: Disturbance, Profile,
    profile spec or None; ``seed``: sensor noise seed (re-applied by ``reset``). Starts with
    ``reset(0.0)``. ``rejected_inputs`` counts ignored dt / held q_cmd.
    """

    def __init__(self, config: Optional[PlantConfig] = None, surface: Any = None,
                 disturbance: Any = None, seed: int = 0) -> None:
        self._cfg = config if config is not None else PlantConfig()
        self._surface = as_surface(surface)
        self._disturbance = as_disturbance(disturbance)
        self._raise_if_bad(self._cfg, self._surface)
        self._seed = seed
        self.rejected_inputs = 0
        self._derive()
        self.reset(0.0)

    @staticmethod
    def _raise_if_bad(cfg: PlantConfig, surface: Optional[Surface]) -> None:
        reasons = check_params(cfg, surface)
        if reasons:
            raise ValueError('plant parameters rejected: ' + '; '.join(reasons))

    def _derive(self) -> None:
        c = self._cfg
        self._m = c.link_model().link_inertia
        self._b = c.motor_inertia * c.gear_ratio ** 2
        self._mgl = c.link_mass * GRAVITY * c.link_length if c.gravity else 0.0
        self._ts = 1.0 / c.servo_rate_hz
        self._h = self._ts / c.substeps_per_servo
        self._gains = servo_gains(c)
        two_pi = 2.0 * math.pi
        self._dth = two_pi / (2 ** c.motor_encoder_bits * c.gear_ratio) \
            if c.motor_encoder_bits else 0.0
        self._dq = two_pi / 2 ** c.link_encoder_bits if c.link_encoder_bits else 0.0
        self._am = 1.0 - math.exp(-two_pi * c.motor_velocity_cutoff_hz * self._ts)
        self._al = 1.0 - math.exp(-two_pi * c.velocity_cutoff_hz * self._ts)
        self._k = self._loop_constants()

    def _loop_constants(self) -> tuple:
        """What :meth:`_advance` reads of the configuration, derived once per configuration
        (names as there: transmission, inertias, friction, servo gains and limit, reference
        model coefficients, periods, encoder steps, filter gains, servo switches)."""
        c, g = self._cfg, self._gains
        invkt, wr, kp, tmax = 1.0 / c.transmission_stiffness, g.omega_r, g.kp, c.tau_max
        return (c.transmission_stiffness, c.transmission_damping, invkt,
                self._b, self._m, 1.0 / self._b, 1.0 / self._m, self._mgl,
                c.motor_viscous, c.motor_coulomb, c.link_viscous, c.link_coulomb,
                1.0 / c.friction_smoothing, kp, g.kd, g.ki, tmax,
                tmax * (1.0 + kp * invkt),  # the integral carries the P term's K_p tau_j / K_t
                wr ** 5, 5.0 * wr ** 4, 10.0 * wr ** 3, 10.0 * wr ** 2, 5.0 * wr,
                self._ts, c.servo_rate_hz, self._h, self._dth, self._dq, self._am, self._al,
                c.servo_enabled, c.servo_gravity_comp, c.servo_feedforward)

    @property
    def config(self) -> PlantConfig:
        return self._cfg

    @property
    def t(self) -> float:
        """Plant time [s]."""
        return self._t

    def set_config(self, config: PlantConfig) -> None:
        """Swap parameters at runtime (ValueError if rejected), keeping the state."""
        self._raise_if_bad(config, self._surface)
        self._cfg = config
        self._derive()
        self._the_prev = _quant(self._th, self._dth)
        self._qe_prev = _quant(self._q, self._dq)
        self._anchor, self._k_servo = self._next_servo, 0

    def set_surface(self, surface: Any) -> None:
        """Replace the contact surface (None removes it); ValueError if too stiff."""
        surface = as_surface(surface)
        self._raise_if_bad(self._cfg, surface)
        self._surface = surface

    def set_disturbance(self, disturbance: Any) -> None:
        """Replace the disturbance torque [Nm] (Disturbance, Profile, spec or None)."""
        self._disturbance = as_disturbance(disturbance)

    def reset(self, q0: float, t0: float = 0.0, seed: Optional[int] = None) -> None:
        """Static equilibrium at q0 [rad], time t0 [s]: the servo holds q0 against G, contact."""
        if not (isinstance(q0, (int, float)) and math.isfinite(q0) and math.isfinite(t0)):
            raise ValueError(f'reset: q0 and t0 must be finite, got {q0!r}, {t0!r}')
        if seed is not None:
            self._seed = seed
        self._rng = np.random.default_rng(self._seed)
        self._t = float(t0)
        q0 = float(q0)
        tau_ext = self._disturbance(t0) if self._disturbance is not None else 0.0
        if self._surface is not None:
            tau_ext += self._surface.contact(t0, q0, 0.0).tau_ext
        tau_j = self._mgl * math.cos(q0) - tau_ext
        kt = self._cfg.transmission_stiffness
        self._q, self._v, self._w, self._th = q0, 0.0, 0.0, q0 + tau_j / kt
        self._q_cmd, self._ref = q0, (q0, 0.0, 0.0, 0.0, 0.0)
        self._the_prev = _quant(self._th, self._dth)
        self._qe_prev = _quant(self._q, self._dq)
        self._wf = self._vf = 0.0
        gc = self._mgl * math.cos(q0) if self._cfg.servo_gravity_comp else 0.0
        self._integ = tau_j - gc - self._gains.kp * (q0 + gc / kt - self._the_prev)
        self._tau_m = self._tau_m_avg = tau_j if self._cfg.servo_enabled else 0.0
        self._anchor, self._k_servo, self._next_servo = self._t, 0, self._t
        self._latch()

    def step(self, dt: float, q_cmd: float) -> None:
        """Advance by dt [s] tracking q_cmd [rad]; a bad dt is ignored, a bad q_cmd held.

        A step whose result would be non-finite is dropped (state and time unchanged).
        """
        if not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0.0:
            self.rejected_inputs += 1
            return
        held, ok_cmd = self._q_cmd, isinstance(q_cmd, (int, float)) and math.isfinite(q_cmd)
        self._q_cmd = float(q_cmd) if ok_cmd else held
        self.rejected_inputs += not ok_cmd
        try:
            ok = self._advance(self._t + dt)
        except (ValueError, OverflowError):  # math.cos(inf) etc.
            ok = False
        if ok:
            self._latch()
        else:  # e.g. an absurd finite command overflowed the reference: drop the step
            self._q_cmd = held
            self.rejected_inputs += 1

    def measure(self) -> Measurement:
        """The measurement latched at the end of the last step (or reset)."""
        return self._meas

    def truth(self) -> GroundTruth:
        t, q, v, c = self._t, self._q, self._v, self._cfg
        tau_j = c.transmission_stiffness * (self._th - q) + c.transmission_damping * (self._w - v)
        d = self._disturbance(t) if self._disturbance is not None else 0.0
        f, pen, inc, qe, kv, te = 0.0, math.nan, False, math.nan, 0.0, d
        if self._surface is not None:
            cs = self._surface.contact(t, q, v)
            f, pen, inc, qe, kv, te = cs.force, cs.penetration, cs.in_contact, cs.qe, cs.kv, \
                cs.tau_ext + d
        return GroundTruth(t, q, v, self._th, self._w, tau_j, self._tau_m, te, f, pen, inc,
                           qe, kv, d)

    def _latch(self) -> None:
        c = self._cfg
        th_e, q_e = _quant(self._th, self._dth), _quant(self._q, self._dq)
        eff = c.transmission_stiffness * (th_e - q_e) if c.effort_source == 'joint_torque' \
            else self._tau_m_avg
        eff += c.effort_bias + c.effort_noise_std * float(self._rng.standard_normal())
        self._meas = Measurement(self._t, q_e, self._vf, eff, th_e, self._wf, self._tau_m)

    def _advance(self, t_end: float) -> bool:  # one flat loop with locals, for speed
        """RK4 to ``t_end``, a servo tick each servo period; False (state kept) if not finite."""
        kt, dt_, invkt, b, m, invb, invm, mgl, cm, fm, cl, fl, ivs, kp, kd, ki, tmax, imax, \
            r5, r4, r3, r2, r1, ts, rate, hmax, dth, dq, am, al, servo_on, gcomp, ff = self._k
        surf, dist, qc = self._surface, self._disturbance, self._q_cmd
        side = surf.side if surf is not None else 0
        th, q, w, v, t, t_start = self._th, self._q, self._w, self._v, self._t, self._t
        tau_m, integ, wf, vf, impulse = self._tau_m, self._integ, self._wf, self._vf, 0.0
        the_p, qe_p, nxt, anchor, ks = self._the_prev, self._qe_prev, self._next_servo, \
            self._anchor, self._k_servo
        m0, m1, m2, m3, m4 = self._ref
        qe0 = qed = kc = dc = de = 0.0
        tanh, cos, sin = math.tanh, math.cos, math.sin

        def acc(th: float, q: float, w: float, v: float, qe: float) -> tuple[float, float]:
            tj = kt * (th - q) + dt_ * (w - v)
            aw = (tau_m - tj - cm * w - fm * tanh(w * ivs)) * invb
            te = de
            if side:
                pen = side * (q - qe)
                if pen > 0.0:
                    f = kc * pen + dc * side * (v - qed)
                    if f > 0.0:
                        te -= side * f
            return aw, (tj + te - mgl * cos(q) - cl * v - fl * tanh(v * ivs)) * invm

        while t_end - t > 1e-12:
            if t >= nxt - _TOL:  # servo tick: sample encoders, filters, reference, tau_m
                th_e, q_e = _quant(th, dth), _quant(q, dq)
                wf += am * ((th_e - the_p) * rate - wf)
                vf += al * ((q_e - qe_p) * rate - vf)
                the_p, qe_p = th_e, q_e
                m4 += ts * (r5 * (qc - m0) - r4 * m1 - r3 * m2 - r2 * m3 - r1 * m4)
                m3 += ts * m4
                m2 += ts * m3
                m1 += ts * m2
                m0 += ts * m1
                if servo_on:
                    gc, gcd = (mgl * cos(m0), -mgl * sin(m0) * m1) if gcomp else (0.0, 0.0)
                    if ff:
                        ref, ref_d = m0 + (m * m2 + gc) * invkt, m1 + (m * m3 + gcd) * invkt
                        u = b * (m2 + m * m4 * invkt) + m * m2 + gc
                    else:
                        ref, ref_d, u = m0 + gc * invkt, m1, gc
                    u += kp * (ref - th_e) + kd * (ref_d - wf) + integ
                    e = m0 - q_e
                    if not ((u >= tmax and e > 0.0) or (u <= -tmax and e < 0.0)):
                        integ = min(max(integ + ki * e * ts, -imax), imax)
                    tau_m = min(max(u, -tmax), tmax)
                else:
                    tau_m = 0.0
                ks += 1
                nxt = anchor + ks * ts
            h = min(hmax, t_end - t, nxt - t)
            if surf is not None:
                qe0, qed, kc, dc = surf.joint_params(t)
            de = dist(t) if dist is not None else 0.0
            h2 = 0.5 * h
            a1w, a1v = acc(th, q, w, v, qe0)
            w2, v2 = w + h2 * a1w, v + h2 * a1v
            a2w, a2v = acc(th + h2 * w, q + h2 * v, w2, v2, qe0 + qed * h2)
            w3, v3 = w + h2 * a2w, v + h2 * a2v
            a3w, a3v = acc(th + h2 * w2, q + h2 * v2, w3, v3, qe0 + qed * h2)
            w4, v4 = w + h * a3w, v + h * a3v
            a4w, a4v = acc(th + h * w3, q + h * v3, w4, v4, qe0 + qed * h)
            h6 = h / 6.0
            th += h6 * (w + 2.0 * (w2 + w3) + w4)
            q += h6 * (v + 2.0 * (v2 + v3) + v4)
            w += h6 * (a1w + 2.0 * (a2w + a3w) + a4w)
            v += h6 * (a1v + 2.0 * (a2v + a3v) + a4v)
            t += h
            impulse += tau_m * h
        if not all(map(math.isfinite, (th, q, w, v, m0, m4, tau_m, integ, wf, vf))):
            return False
        self._th, self._q, self._w, self._v, self._t = th, q, w, v, t_end
        self._tau_m, self._integ, self._wf, self._vf = tau_m, integ, wf, vf
        self._tau_m_avg = impulse / (t - t_start) if t > t_start else tau_m
        self._the_prev, self._qe_prev, self._next_servo = the_p, qe_p, nxt
        self._ref, self._k_servo = (m0, m1, m2, m3, m4), ks
        return True
