"""The force controller's parameters (``ImpedanceConfig``) and their checks (``check_params``).

Pure Python, no clock; the control law is in :mod:`.controller`. The defaults are the shipped
tuning, written once here: the ``impedance_controller`` node's schema
(:mod:`collab_joint_force.schemas.impedance_controller`) takes its defaults from them.

:func:`check_params` rejects, naming the limit (derivation in :mod:`.controller`):

* ``T*B/M >= 1`` (explicit integration of the admittance pole ``-B/M``);
* ``sigma >= T*B/M``: Routh limit of the adaptive damping loop, whose characteristic
  polynomial ``T M s^3 + T B s^2 + rho k_d T s + rho k_d sigma`` is stable iff
  ``sigma < T B / M``, whatever ``rho = k / k_hat`` (M_s, B_s scale together);
* a crossover above ``wc_max_ratio*obs_wn``: ``k_design L^2 / B`` for the scheduled law,
  ``k_env_max L^2 / B`` for fixed gains (constant law, unscheduled adaptive law): with the
  paper's B = 45 and a 44.7 rad/s observer fixed gains are stable only up to ~1.1e4 N/m;
* free motion: damping ratio ``B / (2 sqrt(K_free M)) < 0.7``, ``sqrt(K_free/M) T >= 0.5``;
* malformed values (non-finite, non-positive, unknown law / lag_comp, empty ranges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np


@dataclass(frozen=True)
class ImpedanceConfig:
    """Parameters of ``ImpedanceController`` (SI units, joint space unless noted).

    The defaults are the shipped tuning (checked over the envelope by the sweep,
    ``python -m collab_joint_force.sweep``): the same gains on every surface.  ``M``, ``B``
    are the paper's (Table 1) taken as joint-space admittance.
    """

    law: str = 'adaptive'          # 'adaptive' (shipped) or 'constant' (baseline)
    M: float = 1.2                 # admittance inertia [Nm s^2/rad] (paper Table 1)
    B: float = 45.0                # admittance damping [Nm s/rad] (paper Table 1)
    Kv: float = 10000.0            # nominal environment stiffness [N/m at the link end]
    k_design: float = 10000.0      # stiffness at which M, B apply unscaled [N/m]
    sigma: float = 0.01            # adaptive damping rate, Phi += sigma ef / B per sample
    phi_band: float = 0.1          # Phi grows only while |ef| < phi_band (unwinds always) [Nm]
    phi_max: float = 0.3           # bound on Phi [rad/s]
    K_free: float = 300.0          # free-motion stiffness [Nm/rad]
    ramp_tau: float = 0.05         # onset / Fd-step ramp time constant [s]
    fd_rate_max: float = 20.0      # Fd rate passed through unramped [Nm/s]
    fd_max: float = 20.0           # desired force bound [Nm]
    ef_max: float = 10.0           # force error beyond which a joint gives up and holds [Nm]
    ef_max_time: float = 0.2       # ... for that long [s]
    backoff_speed: float = 0.05    # given up, the command backs off while F > Fd [rad/s]
    release_travel: float = 0.02   # extra travel allowed after contact is lost [rad]
    release_timeout: float = 0.5   # time in release before returning to free motion [s]
    q_min: float | Sequence[float] = -math.pi   # position limits [rad]
    q_max: float | Sequence[float] = math.pi
    v_max: float = 1.0             # command velocity limit [rad/s]
    approach_speed: float = 0.01   # guarded approach: toward the surface with Fd set [rad/s]
    step_max: float = 0.004        # command step limit per cycle [rad]
    dt_max: float = 0.02           # longer periods are integrated as dt_max [s]
    dt_nominal: float = 0.002      # period the parameters are checked at [s]
    lag_comp: str = 'predict'      # observer / servo lag compensation: 'predict' or 'none'
    obs_wn: float = 44.7           # observer lag model: wn [rad/s] (paper Ka = 2000)
    obs_zeta: float = 1.0          # ... and damping ratio
    servo_delay: float = 0.013     # position servo delay (predict: force predicted ahead) [s]
    wc_max_ratio: float = 0.35     # crossover limit relative to obs_wn (check_params)
    k_min: float = 100.0           # stiffness estimate bounds [N/m]
    k_max: float = 1.0e6
    k_env_max: float = 1.0e5       # stiffest surface this configuration is meant for [N/m]
    k_fall_tau: float = 0.1        # the gains' stiffness falls at most e-fold per this [s]
    est_forget: float = 0.7        # estimator forgetting per informative increment
    est_df_min: float = 0.03       # estimator force increment threshold [Nm]
    est_df_break: float = 0.15     # force change without motion = stiffness change [Nm]
    est_dx_min: float = 2.0e-5     # estimator position increment threshold [rad]
    est_window: float = 0.3        # longest increment [s]
    est_f_gate: float = 0.04       # estimator active above this force [Nm]
    est_every: int = 4             # estimator update every this many cycles
    est_holdoff: float = 0.1       # after onset the estimate counts est_onset_bias times [s]
    est_onset_bias: float = 2.0
    est_open_time: float = 0.5     # the estimate learns this long after onset / a break [s]
    est_fd_rate: float = 0.5       # ... and while |Fd'| exceeds this [Nm/s]
    est_recontact: float = 2.0     # a re-contact's estimate stays within this factor of the
    #                                stiffness learnt before it (a surface moving in biases it)
    osc_band: float = 0.15         # oscillation detector: |ef| beyond this is a half-cycle [Nm]
    osc_half_max: float = 0.4      # ... each within this of the previous one [s]
    osc_count: int = 4             # ... this many in a row is an oscillation
    osc_k_gain: float = 2.5        # ... which multiplies the scheduled stiffness (1: off)
    ve_ff: float = 1.0             # surface velocity feedforward and prediction (0: off)
    ve_tau: float = 0.005          # ... low-pass time constant of the estimate [s]
    ve_dead: float = 0.003         # ... dead band: slower is taken as still [rad/s]
    ve_acc: float = 0.4            # ... slew limit: a surface accelerates at most this [rad/s^2]
    ve_noise_k: float = 4.0        # ... the dead band grows by this many noise std of the estimate
    env_command: bool = False      # the command from the predicted surface (issue 23, surface.py)
    env_q_jerk: float = 0.01       # surface EKF: jerk spectral density [(rad/s^3)^2 s]
    env_q_logk: float = 0.02       # ... random walk of ln k [1/s]
    env_r: float = 0.1             # ... force measurement noise std [Nm] (colored: 5x)
    env_alpha: float = 2.0         # ... decay rate of the surface's acceleration [1/s]
    env_f_gate: float = 0.05       # ... updates while the pair's force exceeds this [Nm]
    env_std_v: float = 0.003       # ... prior std of the surface velocity at a contact [rad/s]
    env_std_a: float = 0.02        # ... and of its acceleration [rad/s^2]
    env_std_logk: float = 1.0      # ... and of ln k at a first contact (from Kv)
    env_std_logk_known: float = 0.3  # ... and at a contact after one (from the estimate)
    env_k_gate: float = 0.5        # the command uses the estimate once std(ln k) < this
    env_memory: float = 0.5        # ... and for this long after its last update [s]
    env_blend: float = 0.05        # ... switched in and out over this [s]
    env_slew: float = 0.02         # ... the command moves at most this fast relative to the
    #                                predicted surface [rad/s]
    env_ki: float = 0.0            # ... integral gain on the remaining force error [1/s]
    onset_stop: bool = True        # zero the admittance velocity at contact onset
    schedule: bool = True          # adaptive: scale M, B with the stiffness estimate

    def replace(self, **kw: Any) -> 'ImpedanceConfig':
        return replace(self, **kw)


def _pos(cfg: Any, names: tuple, out: list[str], strict: bool = True) -> None:
    for name in names:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or (v <= 0 if strict else v < 0):
            out.append(f'{name} = {v!r} must be finite and {">" if strict else ">="} 0')


#: the paper's link: 250 mm from the axis to the contact (converts N/m to Nm/rad) [m]
LINK_LENGTH = 0.25
#: the side the environment lies on by default: toward +q
SURFACE_SIDE = 1


def check_params(cfg: Any, dt_nominal: float, link_length: float = LINK_LENGTH) -> list[str]:
    """Return the reasons ``cfg`` (an ``ImpedanceConfig``) is rejected at period ``dt_nominal``.

    An empty list means accepted.  Each reason names the limit it violates (module docstring:
    ``T*B/M < 1``, ``sigma < T*B/M``, crossover ``< wc_max_ratio*obs_wn``, free-motion
    damping and discretization).  ``link_length`` converts N/m at the link end to Nm/rad.
    """
    r: list[str] = []
    if cfg.lag_comp not in ('predict', 'none'):
        r.append(f"lag_comp = {cfg.lag_comp!r} must be 'predict' or 'none'")
    if cfg.law not in ('adaptive', 'constant'):
        r.append(f"law = {cfg.law!r} must be 'adaptive' or 'constant'")
    _pos(cfg, ('M', 'B', 'Kv', 'k_design', 'ramp_tau', 'v_max', 'step_max', 'fd_max',
               'ef_max', 'release_travel', 'release_timeout', 'dt_max', 'dt_nominal', 'k_min',
               'k_max', 'k_env_max', 'k_fall_tau', 'fd_rate_max', 'obs_wn', 'obs_zeta',
               'wc_max_ratio', 'est_df_min', 'est_df_break', 'est_dx_min', 'est_window',
               'est_onset_bias', 'est_fd_rate', 'osc_band', 'osc_half_max', 'backoff_speed',
               'approach_speed', 've_tau', 've_acc', 'env_r', 'env_f_gate', 'env_std_v',
               'env_std_a', 'env_std_logk', 'env_std_logk_known', 'env_k_gate', 'env_memory',
               'env_blend', 'env_slew'),
         r)
    _pos(cfg, ('est_recontact',),
         r)
    _pos(cfg, ('sigma', 'phi_band', 'phi_max', 'K_free', 'ef_max_time', 'servo_delay',
               'est_f_gate', 'est_holdoff', 'est_open_time', 've_ff', 've_dead', 've_noise_k',
               'env_q_jerk', 'env_q_logk', 'env_alpha', 'env_ki'), r,
         strict=False)
    for name, v in (('dt_nominal (argument)', dt_nominal), ('link_length', link_length)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            r.append(f'{name} = {v!r} must be finite and > 0')
    if not (isinstance(cfg.est_every, int) and cfg.est_every >= 1):
        r.append(f'est_every = {cfg.est_every!r} must be an integer >= 1')
    if not (isinstance(cfg.est_forget, (int, float)) and 0.0 < cfg.est_forget <= 1.0):
        r.append(f'est_forget = {cfg.est_forget!r} must be in (0, 1]')
    if not (isinstance(cfg.osc_count, int) and cfg.osc_count >= 2):
        r.append(f'osc_count = {cfg.osc_count!r} must be an integer >= 2')
    if not (isinstance(cfg.osc_k_gain, (int, float)) and 1.0 <= cfg.osc_k_gain < math.inf):
        r.append(f'osc_k_gain = {cfg.osc_k_gain!r} must be finite and >= 1 (1: off)')
    if r:
        return r
    t_b_m = dt_nominal * cfg.B / cfg.M
    if t_b_m >= 1.0:
        r.append(f'T*B/M = {t_b_m:.3g} >= 1: explicit admittance integration limit')
    if cfg.law == 'adaptive' and cfg.sigma >= t_b_m:
        r.append(f'sigma = {cfg.sigma:.3g} >= T*B/M = {t_b_m:.3g}: Routh limit of the '
                 'adaptive damping loop')
    if cfg.K_free > 0:
        wn = math.sqrt(cfg.K_free / cfg.M)
        if wn * dt_nominal >= 0.5:
            r.append(f'sqrt(K_free/M)*T = {wn * dt_nominal:.3g} >= 0.5: free-motion '
                     'discretization limit')
        if cfg.B / (2.0 * math.sqrt(cfg.K_free * cfg.M)) < 0.7:
            r.append('free-motion damping ratio B/(2 sqrt(K_free M)) < 0.7')
    length2 = float(link_length) ** 2
    wc_lim = cfg.wc_max_ratio * cfg.obs_wn
    if cfg.law == 'adaptive' and cfg.schedule:
        wc = cfg.k_design * length2 / cfg.B
        if wc > wc_lim:
            r.append(f'crossover k_design*L^2/B = {wc:.3g} rad/s > wc_max_ratio*obs_wn = '
                     f'{wc_lim:.3g} rad/s')
    else:
        wc = cfg.k_env_max * length2 / cfg.B
        if wc > wc_lim:
            r.append(f'crossover k_env_max*L^2/B = {wc:.3g} rad/s > wc_max_ratio*obs_wn '
                     f'= {wc_lim:.3g} rad/s (fixed gains on the stiffest surface)')
    if cfg.k_min >= cfg.k_max or not cfg.k_min <= cfg.Kv <= cfg.k_max \
            or cfg.k_env_max > cfg.k_max:
        r.append('need k_min <= Kv <= k_max, k_min < k_max and k_env_max <= k_max')
    if cfg.step_max >= cfg.release_travel:
        r.append('step_max must be < release_travel')
    if not np.all(np.asarray(cfg.q_min, dtype=float) < np.asarray(cfg.q_max, dtype=float)):
        r.append('q_min must be < q_max')
    return r
