"""The sweep's physical bound (sweep/bound.py), its verdicts, the estimator's metrics and the
random draw (issue 23): the delays against the package's own observer and plant, the bound
against its closed form, the targets on known results, and a quick draw through the CLI."""

from __future__ import annotations

import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from collab_joint_force.scenarios.measures import compute_one, Series
from collab_joint_force.sweep import bound, draw, grid
from collab_joint_force.sweep.offline import _configs
from collab_joint_force.sweep.verdict import judge_cell, targets

REPO = pathlib.Path(__file__).resolve().parents[1]


def _cfg(cell: grid.Cell) -> tuple:
    sc = grid.scenario(cell)
    return sc, _configs(sc, 'adaptive')


def test_delays_match_the_packages_observer_and_plant() -> None:
    from collab_joint_force.core.sim.plant_config import servo_gains
    from collab_joint_force.schemas.sim_bridge import plant_config
    sc, cfg = _cfg(grid.Cell('m0.3deg_1hz', 10000.0, 'fd0.5', '1x'))
    period = 1.0 / cfg['sim_bridge']['rate']
    d = bound.delays(cfg)
    # the observer: Kb, measured on a ramp through the package's observer
    assert d.observer == pytest.approx(cfg['observer']['Kb'])
    measured = bound.measure_observer_lag(cfg['observer'], period)
    assert measured == pytest.approx(d.observer, abs=2e-4)
    # the servo: measured; the model 5 / w_r + T / 2 within half a millisecond
    model = 5.0 / servo_gains(plant_config(cfg['sim_bridge'])).omega_r + 0.5 * period
    assert d.servo == pytest.approx(model, abs=5e-4)
    assert 0.014 < d.servo < 0.018
    # the law's estimate age: 1 / (8 obs_wn) + ve_tau of its configuration
    assert d.estimate == pytest.approx(0.125 / 44.7 + 0.005, rel=1e-3)
    assert d.total == pytest.approx(d.observer + d.servo + d.estimate)
    # a faster observer shortens tau by exactly its Kb
    fast = bound.delays({**cfg, 'observer': {**cfg['observer'], 'Kb': 0.0224}})
    assert d.total - fast.total == pytest.approx(0.045 - 0.0224)


def test_bound_of_a_sine_is_its_closed_form() -> None:
    cell = grid.Cell('m0.3deg_1hz', 100000.0, 'fd0.5', '1x')
    sc, cfg = _cfg(cell)
    t = np.arange(0.0, sc.duration, 0.002)
    b = bound.cell_bound(sc, cfg, t, 1.0)
    tau = bound.delays(cfg).total
    a, w = math.radians(0.3), 2 * math.pi * 1.0
    kl2 = 100000.0 * 0.25 ** 2
    exact = kl2 * a * math.hypot(1 - math.cos(w * tau), w * tau - math.sin(w * tau))
    assert b['bound_peak'] == pytest.approx(exact, rel=0.01)
    assert exact == pytest.approx(0.5 * kl2 * a * w * w * tau * tau, rel=0.05)
    assert b['bound'] == pytest.approx(2 / math.pi * exact, rel=0.03)   # the mean of |cos|
    assert b['class'] == 'infeasible' and b['loss_ratio'] > 1.0
    sc, cfg = _cfg(grid.Cell('m0.5deg_0.2hz', 10000.0, 'fd2.9', '1x'))
    assert bound.cell_bound(sc, cfg, t, 1.0)['class'] == 'feasible'
    still = bound.cell_bound(sc, cfg, t, None)
    assert still['bound'] == 0.0 and still['window'] is None


def test_bound_of_the_ramp_and_a_stiffness_step() -> None:
    cell = grid.Cell('ramp', None, 'fd2.9', '1x')
    sc, cfg = _cfg(cell)
    t = np.arange(0.0, sc.duration, 0.002)
    b = bound.cell_bound(sc, cfg, t, 1.0)
    tau = bound.delays(cfg).total
    kdot = (30000.0 - 3000.0) / 4.0
    assert b['bound_peak'] == pytest.approx(2.9 * kdot * tau / 3000.0, rel=0.05)
    assert b['bound_motion'] == 0.0 and b['class'] == 'feasible'
    sc, cfg = _cfg(grid.Cell('kdiv3_m0.3deg_0.3hz', 10000.0, 'fd0.5', '1x'))
    b = bound.cell_bound(sc, cfg, t, 1.0)
    assert b['loss_ratio'] >= 2 / 3 and b['class'] == 'marginal'     # 2/3 of Fd lost at once
    sc, cfg = _cfg(grid.Cell('kx3_m0.3deg_0.3hz', 10000.0, 'fd0.5', '1x'))
    up = bound.cell_bound(sc, cfg, t, 1.0)
    assert up['loss_ratio'] < 0.5                    # a stiffer surface presses, never lets go
    assert up['bound_stiffness'] > 0.0


def _series(n: int = 2000, k_scale: float = 1.2, qe_off: float = 0.001) -> Series:
    t = np.arange(n) * 0.002
    force = np.where(t > 0.5, 1.0, 0.0)
    kv = np.where(t < 3.0, 10000.0, 30000.0)
    qe = 0.3 + 0.001 * np.sin(t)
    z = np.zeros(n)
    k_est = k_scale * kv
    k_est[(t >= 3.0) & (t < 3.5)] = 1e9         # inside the second after the step: ignored
    return Series(t=t, force=force, tau_true=None, est=z, flag=z > 0, fd=z + 1.0, q=z,
                  q_cmd=z, q_ref=z, kv=kv, k_est=k_est, phase=z, qe=qe, qe_est=qe + qe_off)


def test_estimator_metrics() -> None:
    s = _series()
    assert compute_one(s, 'k_rel_err', {'stat': 'max'}, 0.0) == pytest.approx(0.2)
    assert compute_one(s, 'k_rel_err', {'stat': 'mean'}, 0.0) == pytest.approx(0.2)
    assert compute_one(s, 'qe_err_mm', {'length': 0.25}, 0.0) == pytest.approx(0.25)
    s.k_est[(s.t > 1.0) & (s.t < 1.4)] = 2e4     # before 1 s of contact (t_c 0.502): ignored
    assert compute_one(s, 'k_rel_err', {}, 0.0) == pytest.approx(0.2)
    s.k_est[(s.t > 2.0) & (s.t < 2.1)] = 2e4     # after: counted
    assert compute_one(s, 'k_rel_err', {}, 0.0) == pytest.approx(1.0)
    s.qe_est = np.full(len(s.t), np.nan)          # the law has no surface estimate
    assert math.isnan(compute_one(s, 'qe_err_mm', {}, 0.0))


def _result(cls: str, err: float, b: float, twin: float = 0.0, stable: bool = True,
            diag: float = math.nan, above: float = 0.0) -> dict:
    cell = grid.Cell('m0.5deg_0.2hz', 10000.0, 'fd2.9', '1x')
    m = {'mean_abs_ef': err, 'peak_force': 3.0, 'ripple_rms': 0.01,
         'contact_lost': 0.0 if stable else 1.0, 'onset_overshoot': 0.0, 'overshoot': 0.1,
         'moving_abs_ef': err, 'above_force_max_s': above, 'k_rel_err_max': 0.1,
         'qe_err_mm_max': math.nan}
    return {'cell': cell.as_dict(), 'metrics': {'adaptive': m, 'constant': dict(m)},
            'info': {'adaptive': {'gave_up': False, 'pressing': False, 'diag_s': diag},
                     'constant': {'gave_up': False}},
            'bound': {'bound': b, 'class': cls, 'window': [1.0, 6.0], 'loss_ratio': 0.1},
            'twin_ef': twin, 'wall_s': 0.0}


def test_bound_verdicts() -> None:
    ok = judge_cell(_result('feasible', 0.05, 0.02, twin=0.011))
    assert ok['bound_ok'] and ok['bound_ratio'] == pytest.approx(2.5)      # <= 2 b + twin
    assert judge_cell(_result('feasible', 0.05, 0.02, twin=0.009))['bound_ok'] is False
    assert judge_cell(_result('feasible', 0.01, 0.02, stable=False))['bound_ok'] is False
    hard = judge_cell(_result('infeasible', 1.0, 0.5))
    assert hard['bound_ok'] is None and hard['hard_ok'] is False
    assert 'no diagnostic' in hard['why_hard']
    assert judge_cell(_result('marginal', 1.0, 0.5, diag=0.4))['hard_ok'] is True
    assert judge_cell(_result('marginal', 1.0, 0.5, diag=1.5))['hard_ok'] is False
    assert judge_cell(_result('marginal', 1.0, 0.5, diag=0.4, above=0.1))['hard_ok'] is False
    j = judge_cell(_result('feasible', 0.05, 0.02))
    assert j['k_ok'] is True and j['qe_ok'] is False            # not estimated: a failure
    rows = targets([_result('feasible', 0.05, 0.02, twin=0.011),
                    _result('infeasible', 1.0, 0.5)])
    by = {r['target'].split(':')[0]: r for r in rows}
    assert by['feasible cells']['passed'] and not by['marginal/infeasible cells']['passed']
    assert 'not estimated' in rows[-1]['worst'] and not rows[-1]['passed']


def test_draw_is_the_envelope_and_repeats() -> None:
    a, b = draw.draw(40, 3), draw.draw(40, 3)
    assert a == b and a != draw.draw(40, 4)
    for c in a:
        assert 1000.0 <= c.stiffness <= 100000.0 and 0.0 <= c.damping <= 50.0
        assert 0.0 <= c.amplitude_deg <= 1.5 and 0.0 <= c.freq_hz <= 1.5
        assert 1.0 <= c.approach_x <= 4.0 and c.fd_kind in draw.FD_KINDS
        assert 0.3 - 1e-9 <= c.fd_max <= 5.0 + 1e-9
        tw = c.still_twin()
        assert tw is not None and tw.t_move is None and tw.name != c.name
    assert {c.fd_kind for c in a} == set(draw.FD_KINDS)
    assert any(c.approach_x == 1.0 for c in a)


def test_quick_random_draw_through_the_cli(tmp_path: pathlib.Path) -> None:
    """Two drawn cells of a fixed seed: the bound, the class, the ratio and the estimator's
    errors are computed and sane, and the report states the seed (not that the law passes)."""
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    out = tmp_path / 'r'
    res = subprocess.run([sys.executable, '-m', 'collab_joint_force.sweep', '--random', '2',
                          '--seed', '11', '--no-plots', '--out', str(out)], cwd=REPO,
                         env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode in (0, 1), res.stdout + res.stderr
    doc = json.loads((out / 'sweep.json').read_text())
    assert doc['random'] == {'cells': 2, 'seed': 11}
    assert 'seed 11' in (out / 'report.md').read_text()
    assert len(doc['cells']) == 2 and len(doc['targets']) == 10
    for c in doc['cells']:
        v, bd = c['verdict'], c['bound']
        assert v['class'] in bound.CLASSES
        assert bd['tau_s'] == pytest.approx(bd['observer_s'] + bd['servo_s'] + bd['estimate_s'],
                                            rel=1e-5)
        assert bd['bound'] > 0.0 and bd['bound_peak'] >= bd['bound']
        if v['class'] == 'feasible':         # its still twin, run for target 6
            assert c['twin'] == c['cell']['name'] + '_still' and c['twin_ef'] >= 0.0
        else:
            assert c['twin'] is None
        assert v['moving_abs_ef'] > 0.0
        assert v['bound_ratio'] == pytest.approx(v['moving_abs_ef'] / bd['bound'], rel=1e-4)
        assert v['k_err'] >= 0.0 or not v['stable']
        assert (v['bound_ok'] is None) == (v['class'] != 'feasible')
    assert all(isinstance(t['passed'], bool) for t in doc['targets'])
    # judged again from the file alone (--rescore): the same verdicts
    again = subprocess.run([sys.executable, '-m', 'collab_joint_force.sweep', '--rescore',
                            str(out / 'sweep.json'), '--no-plots', '--out', str(tmp_path / 'a')],
                           cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == res.returncode, again.stdout + again.stderr
    redo = json.loads((tmp_path / 'a' / 'sweep.json').read_text())
    # the same verdicts; the worst cell's figure may differ in its last digit (rescored from
    # the file's rounded figures)

    def judged(targets: list) -> list:
        return [(t['target'], t['passed'], t['detail']) for t in targets]
    assert judged(redo['targets']) == judged(doc['targets']) and redo['random'] == doc['random']
    for a, b in zip(redo['cells'], doc['cells']):      # the same verdicts (figures rounded)
        va, vb = a['verdict'], b['verdict']
        assert {k: x for k, x in va.items() if not isinstance(x, float)} == \
            {k: x for k, x in vb.items() if not isinstance(x, float)}
        assert va['bound_ratio'] == pytest.approx(vb['bound_ratio'], rel=1e-4)


def test_target7_the_law_says_when_the_surface_moves_beyond_the_loop() -> None:
    """Target 7 scores the law's own diagnostic (``environment.beyond``, published per joint
    in ``~/environment``): on an infeasible cell (100000 N/m moving 0.3 deg at 1 Hz, Fd 2.9:
    the uncancelled motion is 1.05 Fd) it comes within 1 s of the motion, so the cell's hard
    verdict passes (without the field: "no diagnostic"); on a feasible cell the law follows
    (10000 N/m, 0.5 deg at 0.2 Hz, Fd 2.9) it never comes."""
    from collab_joint_force.sweep.run import run_cell
    hard = run_cell(grid.Cell('m0.3deg_1hz', 100000.0, 'fd2.9', '1x'))
    j = judge_cell(hard)
    assert j['class'] == 'infeasible' and j['hard_ok'], j['why_hard']
    assert hard['info']['adaptive']['diag_s'] <= 1.0
    easy = run_cell(grid.Cell('m0.5deg_0.2hz', 10000.0, 'fd2.9', '1x'))
    assert judge_cell(easy)['class'] == 'feasible'
    assert easy['info']['adaptive']['diag_s'] == math.inf
