"""The expectation's own uncertainty (issue 24 item 3; core/law/expect.py ``model_band``):
the band widens by the model error the contact loop has shown, not by a push, and the cases
that latched false collisions before it run clean, the push still detected."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core.law import expect

DT = 0.002


def _controller():
    from collab_joint_force.core.law.controller import ImpedanceController
    from collab_joint_force.core.law.config import ImpedanceConfig
    c = ImpedanceController(ImpedanceConfig(), 1, 0.25, 1.0)
    c.reset([0.29])
    return c


def _settled(c, fd: float = 2.0) -> float:
    for _ in range(600):
        _, st = c.step(DT, 0.29, 0.0, -fd, True, fd, 0.29)
    return -float(st.expected[0])


def test_a_shown_model_error_widens_the_band_a_push_does_not() -> None:
    c = _controller()
    assert _settled(c) == pytest.approx(2.0, abs=0.01)
    # the force falls 1 Nm short of the expectation (a surface giving way, a loop whose
    # stiffness is wrong): for BAND_TAU the expectation allows as much the other way
    _, st = c.step(DT, 0.29, 0.0, -1.0, True, 2.0, 0.29)
    wide = -float(st.expected[0])
    assert wide == pytest.approx(2.0 + expect.BAND_GAIN * 1.0, abs=0.05)
    for _ in range(int(expect.BAND_TAU / DT)):
        _, st = c.step(DT, 0.29, 0.0, -2.0, True, 2.0, 0.29)
    assert -float(st.expected[0]) - 2.0 == pytest.approx(
        (wide - 2.0) * math.exp(-1.0), rel=0.1)          # decays with BAND_TAU
    # more force than expected (a push on top) is no model error: the band stays shut
    c = _controller()
    _settled(c)
    for _ in range(10):
        _, st = c.step(DT, 0.29, 0.0, -3.0, True, 2.0, 0.29)
    assert -float(st.expected[0]) == pytest.approx(2.0, abs=0.02)


def test_the_band_takes_an_explicit_surface_estimates_uncertainty() -> None:
    c = _controller()
    base = _settled(c)
    c.state.env_uncertainty = expect.EnvUncertainty(
        k_rel_std=np.zeros(1), ve_std=np.full(1, 0.01), qe_std=np.zeros(1))
    _, st = c.step(DT, 0.29, 0.0, -2.0, True, 2.0, 0.29)
    cfg, k_s = c.consts.cfg, float(c.state.k_sched[0])
    tau_h = c.consts.lead + cfg.servo_delay + 0.125 / cfg.obs_wn + cfg.ve_tau
    assert -float(st.expected[0]) - base == pytest.approx(
        expect.ENV_SIGMAS * k_s * tau_h * 0.01, rel=0.05)


# ---------------------------------------------------------------- closed loop, offline
def _offline(sc) -> dict:
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.sweep.offline import run_offline
    return compute(run_offline(sc, sc.ours).series, dict(sc.metrics), 0.08)


def _scenario(**doc):
    from collab_joint_force.scenarios.library import read_yaml
    from collab_joint_force.scenarios.spec import DEFAULTS_FILE, FILES, merge_defaults, parse
    base = read_yaml(FILES / DEFAULTS_FILE) or {}
    full = {'name': 'band_test', 'duration': 4.0, 'desired_force': 2.9,
            'environment': {'stiffness': 10000.0},
            'nodes': {'impedance_controller': {'Kv': 50000.0}}, **doc}
    return parse(merge_defaults(full, base), 'band test')


@pytest.mark.parametrize('approach', ['1x', '4x'])
def test_the_sweeps_stiffening_ramp_is_no_collision(approach: str) -> None:
    # k3000-30000, Fd 2.9: the law read the stiffening as a surface moving in, then (k_s x3
    # in 24 ms) as stiffness: its moving-surface term vanished faster than the force (the
    # residual peaked at 0.375 / 0.436 Nm before the band held it)
    from collab_joint_force.sweep import grid
    m = _offline(grid.scenario(grid.Cell('ramp', None, 'fd2.9', approach)))
    assert m['false_collisions'] == 0.0, m
    assert m['collision_residual_peak'] < 0.08, m


def test_a_release_without_fd_is_no_collision() -> None:
    # the soak's release (test_soak: Fd off, the reference back to free space 1 s later):
    # the contact flag falls with ~0.1 Nm still on; the expectation dropped to 0 there
    # (residual 0.14 Nm on the offline soak; one false collision in the soak at 5891faa)
    sc = _scenario(duration=5.0, desired_force={'type': 'steps', 'times': [2.5],
                                                'values': [0.0], 'initial': 2.9},
                   reference={'type': 'piecewise_linear', 'times': [0.0, 1.4, 3.5, 4.5],
                              'values': [0.296, 0.31, 0.31, 0.21]},
                   nodes={'impedance_controller': {'Kv': 2000.0}})
    m = _offline(sc)
    assert m['false_collisions'] == 0.0, m
    assert m['collision_residual_peak'] < 0.08, m


def test_a_push_while_the_surface_moves_is_detected() -> None:
    from collab_joint_force.sweep import grid
    sc = _scenario(environment={'stiffness': 10000.0, 'surface_motion': grid.motion_spec(
                       math.radians(0.5), 0.2)},
                   disturbance={'type': 'steps', 'times': [3.0], 'values': [-1.0],
                                'initial': 0.0},
                   metrics={'collision_detect_ms': {'onset': 3.0},
                            'false_collisions': {'windows': [[0.0, 3.0]]}})
    m = _offline(sc)
    assert m['false_collisions'] == 0.0, m
    assert m['collision_detect_ms'] <= 40.0, m


def test_a_surface_moving_at_the_first_contact_is_no_collision() -> None:
    # the sweep's t0 row: the surface moves from t = 0, so the force stands ~0.4 Nm above Fd
    # when the open window (est_open_time) closes; the expectation stepped from the force
    # measured down to its own course there (residual 0.27 Nm at 1.50 s: one false collision)
    from collab_joint_force.sweep import grid
    m = _offline(grid.scenario(grid.Cell('m0.3deg_0.3hz_t0', 5000.0, 'fd1.5', '1x')))
    assert m['false_collisions'] == 0.0, m


def test_a_push_after_the_moving_first_contact_is_detected() -> None:
    # the hand-over from the force measured must not blind the detector: a 1 Nm push at
    # 2.4 s on the same contact (measured: flagged after 66 ms, 62 ms for one at 1.6 s; a push
    # at 2.0 s, while the surface recedes and the force falls short of the model, hides in
    # the band: the band's documented limit; before the hand-over no push after the false
    # collision was flagged at all)
    from collab_joint_force.sweep import grid
    doc = grid.document(grid.Cell('m0.3deg_0.3hz_t0', 5000.0, 'fd1.5', '1x'))
    sc = _scenario(environment=doc['environment'], desired_force=1.5,
                   disturbance={'type': 'steps', 'times': [2.4], 'values': [-1.0],
                                'initial': 0.0},
                   metrics={'collision_detect_ms': {'onset': 2.4},
                            'false_collisions': {'windows': [[0.0, 2.4]]}})
    m = _offline(sc)
    assert m['false_collisions'] == 0.0, m
    assert m['collision_detect_ms'] <= 100.0, m


def test_the_kx3_step_is_a_declared_collision_detected_at_once() -> None:
    # the kx3 row's stiffness step (1667 -> 5000 N/m under 2.9 Nm) is a 5.8 Nm load step in
    # one cycle: flagged within the declared STEP_IMPACT, and no collision outside it
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.sweep import grid
    from collab_joint_force.sweep.offline import run_offline
    sc = grid.scenario(grid.Cell('kx3_m0.3deg_0.3hz', 5000.0, 'fd2.9', '1x'))
    series = run_offline(sc, sc.ours).series
    m = compute(series, {'false_collisions': dict(sc.metrics['false_collisions']),
                         'all': {'type': 'false_collisions'},
                         'collision_detect_ms': {'onset': grid.K_STEP_AT}}, 0.08)
    assert m['false_collisions'] == 0.0 and m['all'] >= 1.0, m
    assert m['collision_detect_ms'] <= 1e3 * grid.STEP_IMPACT, m
