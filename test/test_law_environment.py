"""The explicit surface estimate (core/law/environment.py) and the command from it
(core/law/surface.py), issue 23."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core.law.environment import fast_force, SurfaceEKF
from collab_joint_force.core.law.estimator import Lag2

L2 = 0.25 ** 2


def _ekf() -> SurfaceEKF:
    """The law's EKF with the shipped parameters, one joint."""
    from collab_joint_force.core.law.config import ImpedanceConfig
    from collab_joint_force.core.law.state import make_env
    return make_env(ImpedanceConfig(), 1, L2)


def _press(k_lin: float, xe, x, t_end: float, seed: int = 0, k0_lin: float = 10000.0):
    """Feed the EKF ``F = k (x - x_e) + noise`` at 500 Hz; returns (EKF, k estimates [N/m],
    x_e errors [rad]) per sample."""
    rng = np.random.default_rng(seed)
    e = _ekf()
    dt, k = 0.002, k_lin * L2
    ks, errs = [], []
    for i in range(int(t_end / dt)):
        t = i * dt
        f = k * (x(t) - xe(t)) + 0.01 * rng.standard_normal()
        if i == 0:
            e.start(np.ones(1, bool), np.array([x(t) - f / (k0_lin * L2)]),
                    np.array([math.log(k0_lin * L2)]), (f / (k0_lin * L2), 0.05, 0.5, 1.0), f)
        else:
            e.predict(dt)
            e.update(np.array([x(t)]), np.array([f]), np.ones(1, bool))
        ks.append(float(e.k[0]) / L2)
        errs.append(float(e.z[0, 0]) - xe(t))
    return e, np.array(ks), np.array(errs)


def test_stiffness_learnt_from_the_joints_own_motion() -> None:
    """A still 30000 N/m surface pressed in steps (Fd 0.75 <-> 1.5 Nm every 0.5 s, moving
    in 20 ms): each step is information on k (the surface would have to jump to explain it),
    the estimate climbs from the prior of 10000 to within 30 % after five steps and 15 % at
    the end, the surface position within 0.1 mrad; between steps it is not observable (the
    joint still: a slow drift of k against x_e costs the model nothing) and barely moves."""
    def x(t: float) -> float:
        n, r = divmod(t, 0.5)
        return 0.3 + 4e-4 * (1.0 + (int(n) % 2) + min(r / 0.02, 1.0) * (1 - 2 * (int(n) % 2)))
    e, ks, errs = _press(30000.0, lambda t: 0.3, x, 3.0)
    assert abs(ks[-1] / 30000.0 - 1.0) < 0.15, ks[-1]
    assert abs(errs[-1]) < 1e-4
    assert np.all(np.abs(ks[1250:] / 30000.0 - 1.0) < 0.3), ks[1250:].min()


def test_a_moving_surface_does_not_drag_the_stiffness() -> None:
    """The case the increments' estimator failed (issue 23, point 3): a 10000 N/m surface
    moving 1 deg at 0.5 Hz, the joint following it under a constant force. The EKF holds k
    within 30 % of the truth and tracks the surface's velocity; the motion is a state of
    its model, not a change of k."""
    A, w = math.radians(1.0), 2 * math.pi * 0.5

    def xe(t: float) -> float:
        return 0.3 + A * math.sin(w * t)

    pen = 1.5 / (10000.0 * L2)
    # the joint follows 20 ms late (its loop's delay): the penetration varies with the motion
    e, ks, errs = _press(10000.0, xe, lambda t: xe(t - 0.02) + pen, 6.0)
    assert np.all(np.abs(ks[500:] / 10000.0 - 1.0) < 0.3), (ks.min(), ks.max())
    assert np.max(np.abs(errs[1000:])) < 2e-3      # 0.5 mm at the link end (the target)
    t_end = 6.0 - 0.002
    assert abs(float(e.z[0, 1]) - A * w * math.cos(w * t_end)) < 0.2 * A * w


def test_fast_force_undoes_the_observer_lag() -> None:
    """``tau_hat - (tau_j - H tau_j)`` is the external torque itself, without the observer's
    lag, when the rest of the link's balance ``D = tau_ext + tau_j`` is slow (a step of the
    external torque: the lagged estimate is half way after 34 ms, the complementary one
    exact at once)."""
    dt, wn = 0.002, 44.7
    obs, lag_j = Lag2((1,), wn, 1.0), Lag2((1,), wn, 1.0)
    D = 3.5                            # gravity and friction: constant
    lag_j.y[:] = D
    for i in range(100):
        tau_ext = -2.0 if i >= 10 else 0.0
        tau_j = D - tau_ext
        tau_hat = obs.update(np.array([tau_ext]), dt).copy()
        jl = lag_j.update(np.array([tau_j]), dt)
        fast = fast_force(tau_hat, np.array([tau_j]), jl)
        assert abs(fast[0] - tau_ext) < 1e-9
        if i == 27:
            assert abs(tau_hat[0] - tau_ext) > 0.5      # the observer still lags here


def test_no_force_puts_the_surface_beyond_the_link() -> None:
    e = _ekf()
    e.start(np.ones(1, bool), np.array([0.3]), np.array([math.log(625.0)]),
            (1e-4, 0.05, 0.5, 0.3))
    e.clamp_free(np.array([0.302]), np.ones(1, bool))
    assert e.z[0, 0] == pytest.approx(0.302)
    e.clamp_free(np.array([0.2]), np.ones(1, bool))
    assert e.z[0, 0] == pytest.approx(0.302)


def _moving_from_t0(ours: dict) -> dict:
    """Issue 23, point 5: 10000 N/m moving 0.3 deg at 0.3 Hz from t = 0, Fd = 1.5 Nm."""
    from collab_joint_force.scenarios.library import read_yaml
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.scenarios.spec import DEFAULTS_FILE, FILES, merge_defaults, parse
    from collab_joint_force.sweep import grid
    from collab_joint_force.sweep.offline import run_offline
    d = grid.document(grid.Cell('m0.3deg_1hz', 10000.0, 'fd0.5', '1x'))
    d.update(name='moving_t0', duration=6.0, desired_force=1.5)
    d['environment']['surface_motion'] = {'type': 'sine', 'amplitude': math.radians(0.3),
                                          'freq_hz': 0.3}
    doc = merge_defaults(d, read_yaml(FILES / DEFAULTS_FILE) or {})
    v = doc['variants'][doc['ours']]
    v['impedance_controller'] = {**v.get('impedance_controller', {}), **ours}
    sc = parse(doc, 'moving_t0')
    metrics = {'mean_abs_ef': {}, 'contact_lost': {}, 'peak_force': {}}
    return {law: compute(run_offline(sc, law).series, metrics, 0.3)
            for law in ('adaptive', 'constant')}


def test_command_from_the_surface_on_a_surface_moving_at_first_contact() -> None:
    """With ``env_command`` the moving-from-t=0 case keeps its contact and its mean |ef| is
    under half the constant baseline's (measured 0.07 Nm against 0.32; the admittance alone
    1.30 with two contact losses)."""
    m = _moving_from_t0({'env_command': True})
    assert m['adaptive']['contact_lost'] == 0
    assert m['adaptive']['mean_abs_ef'] < 0.5 * m['constant']['mean_abs_ef']


def test_the_commands_slew_limit_keeps_the_contact() -> None:
    """The command moves at most ``env_slew`` relative to the predicted surface: the joint
    torque's fast part carries the link's inertia, so a jerk of the command feeds back through
    the estimate. On the sweep cell 2000 N/m, 1 deg at 0.5 Hz, Fd 2.9 Nm, 4x approach the
    contact holds with the limit and is lost without it (measured: 0 and 2 losses, mean |ef|
    0.23 and 2.47 Nm; with the first estimator it was the 5000 N/m, 0.3 deg at 1 Hz cell)."""
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.sweep import grid
    from collab_joint_force.sweep.offline import run_offline
    cell = grid.Cell('m1deg_0.5hz', 2000.0, 'fd2.9', '4x')
    lost = []
    for slew in (None, 100.0):
        ours = {'env_command': True} if slew is None else {'env_command': True,
                                                           'env_slew': slew}
        sc = grid.scenario(cell, {'impedance_controller': ours})
        m = compute(run_offline(sc, 'adaptive').series, {'contact_lost': {}}, 0.3)
        lost.append(m['contact_lost'])
    assert lost[0] == 0 and lost[1] > 0, lost


def test_beyond_is_the_bound_on_the_estimated_surface() -> None:
    """``beyond``: (1/2) a tau^2 k against Fd / 2, on the credible part of the acceleration
    (less one std), held at its peak and decaying. 30000 N/m (1875 Nm/rad) accelerating at
    0.21 rad/s^2 (0.3 deg at 1 Hz) over the loop's 66 ms leaves 0.86 Nm: beyond Fd 1.5, not
    Fd 2.9; an acceleration inside its own std is no evidence; the held peak keeps the flag
    while the acceleration passes zero."""
    from collab_joint_force.core.law.environment import beyond
    k, tau = np.full(2, 30000.0 * L2), 0.066
    fd = np.array([1.5, 2.9])
    far, peak = beyond(np.full(2, 0.21), np.zeros(2), k, tau, fd, np.zeros(2), 1.0)
    assert far.tolist() == [True, False]
    assert 0.5 * peak[0] * tau ** 2 * k[0] == pytest.approx(0.86, abs=0.01)
    far, _ = beyond(np.full(2, 0.21), np.full(2, 0.3), k, tau, fd, np.zeros(2), 1.0)
    assert not far.any()
    far, peak2 = beyond(np.zeros(2), np.zeros(2), k, tau, fd, peak, math.exp(-0.002 / 2.0))
    assert far.tolist() == [True, False] and peak2[0] < peak[0]


def _soft_and_still_cells() -> dict:
    """k_hat / k (median, one second after the contact) of two sweep cells, the estimate
    only (``env_command`` off, as shipped)."""
    from collab_joint_force.sweep import grid
    from collab_joint_force.sweep.offline import run_offline
    out = {}
    for cell in (grid.Cell('m0.5deg_0.2hz', 2000.0, 'fd0.5', '1x'),
                 grid.Cell('still', 10000.0, 'fd2.9', '1x')):
        s = run_offline(grid.scenario(cell), 'adaptive').series
        tc = s.t[np.nan_to_num(s.force) > 0.0][0]
        sel = (s.t > tc + 1.0) & np.isfinite(s.k_est)
        out[cell.name] = float(np.median(s.k_est[sel] / s.kv[sel]))
    return out


def test_the_joints_approach_is_not_read_as_surface_motion() -> None:
    """The soft-surface failure (issue 23's env helper): the joint's own approach read as the
    surface moving with it, the coloured force error as information, the onset lost before the
    contact flag. With the surface's motion prior at rest and smooth (``env_q_jerk``,
    ``env_std_v``), the noise at its correlated level (``env_r``) and the estimate started on
    the pair's force: 2000 N/m moving 0.5 deg at 0.2 Hz under 0.5 Nm reads 1.95x (17.1x
    before), still 10000 N/m under 2.9 Nm 1.006x (2.0x before)."""
    r = _soft_and_still_cells()
    assert r['k2000_m0.5deg_0.2hz_fd0.5_1x'] < 2.5, r
    assert abs(r['k10000_still_fd2.9_1x'] - 1.0) < 0.1, r
