"""The force-law sweep: its grid, its offline path against the node runner, the verdicts, the
ripple metric, the CLI, and the quick sweep's targets (a regression of the law fails here)."""

from __future__ import annotations

import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from collab_joint_force.core.metrics import ripple_rms
from collab_joint_force.sweep import grid
from collab_joint_force.sweep.verdict import judge_cell, stable, targets

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_grid_is_the_issue_grid() -> None:
    cells = grid.cells()
    assert len(cells) == (5 * 4 + 1) * 3 * 2 + 5 * (4 * 2 + 3 * 2 + 3 + 3 + 2)
    assert len({c.name for c in cells}) == len(cells)
    assert {c.stiffness for c in cells if c.motion == 'ramp'} == {None}
    quick = grid.quick_cells()
    assert len(quick) == 12 and set(quick) <= set(cells)


def test_cells_are_valid_scenarios_with_the_same_controller_everywhere() -> None:
    seen = set()
    for cell in (grid.Cell('still', 2000.0, 'fd0.5', '1x'),
                 grid.Cell('m0.3deg_1hz', 100000.0, 'fd_sine', '4x'),
                 grid.Cell('ramp', None, 'fd2.9', '1x')):
        sc = grid.scenario(cell)
        assert sc.ours == 'adaptive' and sc.baseline == 'constant'
        params = sc.node_params('adaptive')['impedance_controller']
        seen.add(json.dumps(params, sort_keys=True))
        bridge = sc.bridge_params()
        if cell.motion == 'ramp':
            assert 'stiffness_schedule' in bridge
            assert bridge['surface_stiffness'] == 30000.0
        else:
            assert bridge['surface_stiffness'] == cell.stiffness
        speed = 0.01 * grid.APPROACH[cell.approach]
        assert sc.reference(0.1) - sc.reference(0.0) == pytest.approx(0.1 * speed)
    assert len(seen) == 1, 'the law must not know which cell it is in'


def test_ours_override_reaches_only_our_variant() -> None:
    sc = grid.scenario(grid.Cell('still', 2000.0, 'fd0.5', '1x'),
                       {'impedance_controller': {'approach_speed': 0.02}})
    assert sc.node_params('adaptive')['impedance_controller']['approach_speed'] == 0.02
    assert 'approach_speed' not in sc.node_params('constant')['impedance_controller']


def test_ripple_sees_a_limit_cycle_not_a_slow_surface() -> None:
    t = np.arange(0.0, 2.0, 0.002)
    slow = 0.3 * np.sin(2 * np.pi * 1.0 * t) + 0.05 * t
    fast = 0.1 * np.sin(2 * np.pi * 6.0 * t)
    assert ripple_rms(t, slow) < 0.002
    assert ripple_rms(t, fast) == pytest.approx(0.1 / math.sqrt(2), rel=0.02)
    assert ripple_rms(t, slow + fast) == pytest.approx(0.1 / math.sqrt(2), rel=0.03)
    assert math.isnan(ripple_rms(t[:8], fast[:8]))


def _result(ours: dict, base: dict, cell: grid.Cell, gave_up: bool = False) -> dict:
    return {'cell': cell.as_dict(), 'metrics': {'adaptive': ours, 'constant': base},
            'info': {'adaptive': {'gave_up': gave_up}, 'constant': {'gave_up': False}},
            'wall_s': 0.0}


def test_verdicts_on_known_metrics() -> None:
    good = {'mean_abs_ef': 0.1, 'peak_force': 3.0, 'ripple_rms': 0.01, 'contact_lost': 0.0,
            'onset_overshoot': 0.05, 'overshoot': 0.1}
    assert stable(good, {}, 'fd2.9')[0]
    assert not stable({**good, 'peak_force': 6.0}, {}, 'fd2.9')[0]      # > 2.9 + 2.9
    assert not stable({**good, 'ripple_rms': 0.2}, {}, 'fd2.9')[0]
    assert not stable({**good, 'contact_lost': 1.0}, {}, 'fd2.9')[0]
    assert not stable(good, {'gave_up': True}, 'fd2.9')[0]
    assert not stable({**good, 'peak_force': math.nan}, {}, 'fd2.9')[0]
    cell = grid.Cell('still', 10000.0, 'fd2.9', '1x')
    j = judge_cell(_result(good, {**good, 'mean_abs_ef': 0.15}, cell))
    assert j['stable'] and j['ratio_ok'] and j['onset_ok']
    assert j['ratio'] == pytest.approx(0.1 / 0.15)
    j = judge_cell(_result({**good, 'onset_overshoot': 0.3}, good, cell))
    assert j['onset_ok'] is False                         # limit max(0.25, 0.29)
    stiff = grid.Cell('still', 100000.0, 'fd2.9', '1x')
    assert judge_cell(_result({**good, 'onset_overshoot': 3.0}, good, stiff))['onset_ok'] \
        is None                                           # the target skips > 30000 N/m
    rows = targets([_result(good, {**good, 'mean_abs_ef': 0.3}, cell),
                    _result({**good, 'mean_abs_ef': 0.2}, good, stiff)])
    assert [r['passed'] for r in rows][:5] == [True, False, False, True, True]
    assert 'k100000' in rows[1]['worst']
    rows = targets([_result({**good, 'false_collisions': 2.0}, good, cell),
                    _result({**good, 'false_collisions': 0.0}, good, stiff)])
    assert not rows[4]['passed'] and rows[4]['worst'].startswith(f'{cell.name}: 2')
    assert rows[4]['detail'] == '1 of 2 cells without one'


# the still cell (13 s) is -m slow (make test's budget): the moving one covers more of the path
@pytest.mark.parametrize('cell', [pytest.param(grid.Cell('still', 30000.0, 'fd0.5', '4x'),
                                               marks=pytest.mark.slow),
                                  grid.Cell('m0.3deg_1hz', 10000.0, 'fd_sine', '1x')],
                         ids=lambda c: c.name)
def test_offline_path_scores_as_the_node_runner(cell: grid.Cell, tmp_path: pathlib.Path
                                                ) -> None:
    """The sweep's offline loop and the real nodes (in-process, lockstep) on the same cell
    give the same metrics: the offline path may stand in for the node runner."""
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.scenarios.runner import run_variant
    from collab_joint_force.scenarios.score import score_bag
    from collab_joint_force.sweep.offline import run_offline
    sc = grid.scenario(cell)
    for law in ('adaptive', 'constant'):
        off = compute(run_offline(sc, law).series, sc.metrics, 0.08)
        res = run_variant(sc, law, tmp_path / law)
        assert not res.error, res.error
        on = score_bag(str(tmp_path / law))['metrics']
        for name, value in off.items():
            assert value == pytest.approx(on[name], rel=1e-9, abs=1e-12, nan_ok=True), \
                f'{cell.name} {law} {name}: offline {value} vs nodes {on[name]}'


def _sweep(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    return subprocess.run([sys.executable, '-m', 'collab_joint_force.sweep', *args], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=timeout)


def test_cli_refuses_bad_arguments_in_one_line(tmp_path: pathlib.Path) -> None:
    for args in (['-p', 'approach_speed:=0.02'], ['-p', 'impedance_controller.nope:=1.0'],
                 ['-p', 'impedance_controller.approach_speed:=-1.0'], ['--cells', 'zzz']):
        res = _sweep(*args, '--out', str(tmp_path / 'x'))
        assert res.returncode == 2, (args, res.stdout, res.stderr)
        assert res.stderr.startswith('error: ') and res.stderr.count('\n') == 1, res.stderr
        assert 'Traceback' not in res.stderr
    assert not (tmp_path / 'x').exists()


def test_quick_sweep_keeps_every_verdict_it_had(tmp_path: pathlib.Path) -> None:
    """The quick grid through the CLI: files written, and every verdict that held on a quick
    cell when the law was accepted (test/sweep_quick_expected.json, written by
    tools/sweep_expected.py) still holds: a change of the law that breaks one fails here.
    Cells that fail today (stated in the README) are expected to fail; an improvement passes
    and is printed."""
    out = tmp_path / 'quick'
    res = _sweep('--quick', '--out', str(out))
    assert res.returncode in (0, 1), res.stdout + res.stderr
    doc = json.loads((out / 'sweep.json').read_text())
    assert len(doc['cells']) == 12
    assert (out / 'report.md').is_file() and (out / 'heatmap_mean_abs_ef.png').is_file()
    assert ('worst cells' in res.stdout) == any(not t['passed'] for t in doc['targets'])
    expected = json.loads((REPO / 'test' / 'sweep_quick_expected.json').read_text())['cells']
    assert set(expected) == {c['cell']['name'] for c in doc['cells']}
    lost, gained = [], []
    for c in doc['cells']:
        v = c['verdict']
        now = {'stable': v['stable'], 'ratio_ok': v['ratio_ok'], 'onset_ok': v['onset_ok'],
               'half': v['ratio'] is not None and v['ratio'] <= 0.5}
        for key, was in expected[c['cell']['name']].items():
            if was is True and now[key] is not True:
                lost.append(f"{c['cell']['name']}: {key} held, now {now[key]} "
                            f"({v['why_unstable'] or ''} ratio {v['ratio']})")
            elif was is False and now[key] is True:
                gained.append(f"{c['cell']['name']}: {key}")
    if gained:
        print('verdicts gained (rewrite the expectations):', gained)
    assert not lost, '\n'.join(lost) + '\n' + res.stdout
