"""The demo end to end (quick subset), its report against the bags, determinism, scenario
validation, and the scoring of synthetic bags with known answers."""

from __future__ import annotations

import json
import math
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from collab_joint_force.scenarios import library, spec
from collab_joint_force.scenarios.score import clean, score_bag

REPO = pathlib.Path(__file__).resolve().parents[1]
ISSUE_SCENARIOS = (['paper_4_1', 'paper_4_2_10000', 'paper_4_2_2000', 'paper_4_3',
                    'collision_5_1']
                   + [f'still_{s}_{f}' for s in ('soft', 'medium', 'stiff')
                      for f in ('0.2', '0.8', '2.9')]
                   + ['moving_0.5deg_0.2hz', 'moving_1deg_0.2hz', 'moving_2deg_0.5hz'])


def _demo(*args: str, timeout: float = 150.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    return subprocess.run([sys.executable, '-m', 'collab_joint_force.demo', *args], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope='module')
def quick(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """One quick demo run shared by the tests of this module."""
    out = tmp_path_factory.mktemp('demo') / 'quick'
    res = _demo('--quick', '--out', str(out))
    assert res.returncode == 0, f'demo failed ({res.returncode}):\n{res.stdout}\n{res.stderr}'
    assert 'targets met' in res.stdout
    (out / 'stdout.txt').write_text(res.stdout)
    return out


# ------------------------------------------------------------------ the quick run
def test_quick_run_writes_report_metrics_bags_and_plots(quick: pathlib.Path) -> None:
    doc = json.loads((quick / 'metrics.json').read_text())
    assert set(doc) == {'scenarios', 'targets', 'versions'}
    for name in ('still_medium_0.8', 'paper_4_1', 'collision_5_1'):
        sc = library.load(name)
        assert set(doc['scenarios'][name]) == set(sc.variants)
        for metrics in doc['scenarios'][name].values():
            assert set(metrics) == set(sc.metrics)
            assert all(v is None or isinstance(v, (int, float)) for v in metrics.values())
        assert (quick / 'bags' / f'{name}__{sc.ours}' / 'metadata.yaml').is_file()
        png = quick / f'{name}.png'
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20000
    assert set(doc['scenarios']['paper_4_1']) == {'somo', 'fomo'}
    assert doc['targets']['paper_4_1']['detect_step_ms'] == {'max': 15.0}
    report = (quick / 'report.md').read_text()
    assert 'python -m collab_joint_force.demo --quick' in report
    assert '| paper_4_1 | detect_step_ms |' in report
    assert 'collab_joint_force' in doc['versions'] and 'python' in doc['versions']


def test_progress_and_table_in_the_terminal(quick: pathlib.Path) -> None:
    text = (quick / 'stdout.txt').read_text()
    assert '3 scenarios, 6 runs, 36.0 s simulated' in text
    assert '[6/6] ' in text and 'simulated 36.0/36.0 s | elapsed' in text
    for line in ('paper_4_1            detect_step_ms', 'still_avg            ss_mean_abs_ef'):
        assert line in text


def _quick_targets(doc: dict) -> list:
    """(scenario, metric, passed) of every target the quick run's scenario files (and the
    aggregates over them, ``_aggregates.yaml``) set, judged here from metrics.json by the
    rule of scenarios/report.py's docstring."""
    from collab_joint_force.demo import QUICK
    scenarios = [library.load(name) for name in QUICK]
    out = []

    def passed(target: dict, ours: object, base: object) -> bool:
        if ours is None:
            return False
        ok = ours <= target.get('max', math.inf) and ours >= target.get('min', -math.inf)
        if 'vs_baseline' in target:
            ok = ok and base is not None and (
                (math.isinf(base) and math.isfinite(ours)) or ours <= target['vs_baseline'] * base)
        return ok
    for sc in scenarios:
        for metric, target in sc.targets.items():
            ours = doc['scenarios'][sc.name][sc.ours][metric]
            base = doc['scenarios'][sc.name][sc.baseline][metric]
            out.append((sc.name, metric, passed(target, ours, base)))
    aggs = library.read_yaml(spec.FILES / '_aggregates.yaml')
    for name, agg in aggs.items():
        members = [sc for sc in scenarios if sc.name in agg['of']]
        if not members:
            continue
        for metric, target in agg.get('targets', {}).items():
            def mean(variant: str) -> object:
                xs = [doc['scenarios'][sc.name][variant][metric] for sc in members]
                return None if None in xs else sum(xs) / len(xs)
            out.append((name, metric, passed(target, mean(members[0].ours),
                                             mean(members[0].baseline))))
    return out


def test_summary_counts_the_scenario_files_targets(quick: pathlib.Path) -> None:
    """'N of M targets met': M is every target the quick scenarios' files set, N those the
    figures of metrics.json meet, and each target's row says PASS or FAIL accordingly."""
    doc = json.loads((quick / 'metrics.json').read_text())
    targets = _quick_targets(doc)
    met = sum(ok for _, _, ok in targets)
    assert len(targets) >= 8, targets       # 5 + 2 + 1 in the files today
    line = f'{met} of {len(targets)} targets met'
    if met < len(targets):
        line += f'; {len(targets) - met} FAIL'
    text = (quick / 'stdout.txt').read_text()
    assert line in text.splitlines(), (line, text[-400:])
    assert f'**{line}' in (quick / 'report.md').read_text()
    marks = {}
    for row in text.splitlines():
        found = re.search(r' (PASS|FAIL)( |$)', row)
        if found and 'targets met' not in row:
            marks[tuple(row.split()[:2])] = found.group(1)
    assert marks == {(sc, m): 'PASS' if ok else 'FAIL' for sc, m, ok in targets}


def test_report_figures_are_the_bags_scores(quick: pathlib.Path) -> None:
    """Re-score every bag from scratch: metrics.json holds exactly those numbers."""
    doc = json.loads((quick / 'metrics.json').read_text())
    bags = sorted((quick / 'bags').iterdir())
    assert bags
    for bag in bags:
        scen, variant = bag.name.split('__')
        res = score_bag(str(bag))
        assert (res['scenario'], res['variant']) == (scen, variant)
        assert res['force_source'] == 'truth'
        assert {k: clean(v) for k, v in res['metrics'].items()} == \
            doc['scenarios'][scen][variant]
    # the CLI prints the same as JSON
    bag = quick / 'bags' / 'still_medium_0.8__adaptive'
    cli = _demo('score', str(bag), '--json', timeout=60)
    assert cli.returncode == 0, cli.stderr
    assert json.loads(cli.stdout)['metrics'] == doc['scenarios']['still_medium_0.8']['adaptive']


def test_runs_repeat_exactly(quick: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """The same scenario again, one run at a time (the quick run had two at once): identical
    metrics, and identical recorded ground truth."""
    out = tmp_path / 'again'
    res = _demo('--scenarios', 'still_medium_0.8', '--jobs', '1', '--no-plots', '--out',
                str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    first = json.loads((quick / 'metrics.json').read_text())['scenarios']['still_medium_0.8']
    again = json.loads((out / 'metrics.json').read_text())['scenarios']['still_medium_0.8']
    assert again == first
    from collab_joint_force.scenarios.score import read
    a, _ = read(str(quick / 'bags' / 'still_medium_0.8__adaptive'))
    b, _ = read(str(out / 'bags' / 'still_medium_0.8__adaptive'))
    for key in ('truth_t', 'truth', 'et', 'st', 'fd', 'ref'):
        assert np.array_equal(np.asarray(a[key], float), np.asarray(b[key], float),
                              equal_nan=True), key


def test_parameter_change_applied_at_run_time(quick: pathlib.Path) -> None:
    report = (quick / 'report.md').read_text()
    assert "sim_bridge {'surface_stiffness': 0.0} at 4 s ok" in report
    doc = json.loads((quick / 'metrics.json').read_text())
    assert doc['scenarios']['collision_5_1']['adaptive']['resume_s'] is not None


@pytest.mark.slow
def test_separate_processes_give_the_same_results_within_noise(quick: pathlib.Path,
                                                               tmp_path: pathlib.Path) -> None:
    """--processes: the nodes over DDS, the parameter change through the parameter service."""
    res = _demo('--processes', '--scenarios', 'collision_5_1', '--no-plots', '--out',
                str(tmp_path / 'p'), timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    report = (tmp_path / 'p' / 'report.md').read_text()
    assert 'run: processes' in report and "{'surface_stiffness': 0.0} at 4 s ok" in report
    ref = json.loads((quick / 'metrics.json').read_text())['scenarios']['collision_5_1']
    got = json.loads((tmp_path / 'p' / 'metrics.json').read_text())['scenarios']
    for variant, metrics in ref.items():
        m = got['collision_5_1'][variant]
        assert m['peak_force'] == pytest.approx(metrics['peak_force'], rel=0.15)
        assert m['resume_s'] == pytest.approx(metrics['resume_s'], abs=0.05)
        assert m['detect_ms'] == pytest.approx(metrics['detect_ms'], abs=10.0)


def test_out_folder_of_something_else_is_refused(tmp_path: pathlib.Path) -> None:
    (tmp_path / 'precious.txt').write_text('keep me')
    res = _demo('--scenarios', 'still_medium_0.8', '--out', str(tmp_path), timeout=60)
    assert res.returncode != 0 and 'not written by the demo' in res.stderr
    assert (tmp_path / 'precious.txt').read_text() == 'keep me'


# ------------------------------------------------------------------ scenario files
def test_every_issue_scenario_ships_and_loads() -> None:
    assert set(ISSUE_SCENARIOS) <= set(library.available())
    for name in ISSUE_SCENARIOS:
        sc = library.load(name)
        assert sc.name == name and sc.ours in sc.variants and sc.baseline in sc.variants
        if name == 'paper_4_1':
            assert {v: p['observer']['order'] for v, p in sc.variants.items()} == \
                {'somo': 2, 'fomo': 1}
            assert not sc.controller
        else:
            assert set(sc.variants) == {'adaptive', 'constant'}
    # the controller's Kv wrong by x5 against the simulated surface, the same other gains
    gains = set()
    for name in ISSUE_SCENARIOS[5:]:
        sc = library.load(name)
        ctl = sc.node_params('adaptive')['impedance_controller']
        assert ctl['Kv'] == pytest.approx(5.0 * sc.environment['stiffness'])
        gains.add(tuple(sorted((k, v) for k, v in ctl.items() if k != 'Kv')))
    assert len(gains) == 1


def _base() -> dict:
    return {'name': 'x', 'duration': 1.0, 'desired_force': 1.0,
            'environment': {'stiffness': 2000.0},
            'variants': {'a': {'impedance_controller': {'law': 'adaptive'}}},
            'ours': 'a', 'baseline': 'a', 'metrics': {'overshoot': {}}}


@pytest.mark.parametrize('patch, message', [
    ({'durations': 1.0}, "unknown key(s) ['durations']"),
    ({'duration': -1.0}, "'duration' must be > 0"),
    ({'desired_force': {'type': 'sine', 'freq': 1}}, 'desired_force: profile sine: unknown key'),
    ({'environment': {'stiffness': 'hard'}}, "'stiffness' must be a finite number"),
    ({'environment': {'side': 0}}, 'environment.side must be +1 or -1'),
    ({'environment': {'stiffness': -500.0}}, 'environment.stiffness: must be >= 0 N/m'),
    ({'environment': {'stiffness': {'type': 'steps', 'times': [0.5], 'values': [-5.0],
                                    'initial': 1000.0}}},
     'environment.stiffness: the schedule goes down to -5 N/m'),
    ({'environment': {'stiffness': 2.0e9}}, 'environment.stiffness: surface_stiffness = '
                                            '2000000000.0 is outside its range'),
    ({'nodes': {'observer': {'Ka': -1.0}}}, 'nodes.observer: Ka = -1.0 is outside its range'),
    ({'nodes': {'observer': {'Kaa': 1.0}}}, "nodes.observer: unknown parameter 'Kaa'"),
    ({'nodes': {'planner': {}}}, "nodes: unknown key(s) ['planner']"),
    ({'nodes': {'sim_bridge': {'seed': 3}}}, 'come from environment, sensor, seed and q0'),
    ({'changes': [{'time': 0.5, 'node': 'observer', 'set': {'order': 1.5}}]},
     'changes[0].set: order must be an integer'),
    ({'changes': [{'time': 0.5, 'node': 'observer', 'set': {'model': 'two_link'}}]},
     "parameter 'model' is read-only at run time"),
    ({'changes': [{'time': 5.0, 'node': 'observer', 'set': {'Ka': 1.0}}]},
     'time 5 s must be within [0, duration 1) s'),
    ({'ours': 'b'}, "'ours' must name one of the variants ['a']"),
    ({'metrics': {'overshot': {}}}, "unknown metric type 'overshot'"),
    ({'metrics': {'overshoot': {'windw': [0, 1]}}}, 'metrics.overshoot: unknown key(s)'),
    ({'targets': {'rms_ef': {'max': 1.0}}}, 'targets.rms_ef: no such metric'),
    ({'targets': {'overshoot': {'below': 1.0}}}, "targets.overshoot: unknown key(s) ['below']"),
    ({'name': 'y'}, "name 'y' must equal the file name 'x'"),
])
def test_validation_errors_name_the_key(patch: dict, message: str) -> None:
    doc = _base()
    for k, v in patch.items():
        doc[k] = v
    with pytest.raises(spec.ScenarioError) as exc:
        spec.parse(doc, 'x.yaml', 'x')
    assert str(exc.value).startswith('x.yaml')
    assert message in str(exc.value)


def test_file_errors_are_one_line(tmp_path: pathlib.Path) -> None:
    bad = tmp_path / 'broken.yaml'
    bad.write_text('name: broken\nduration: [1\n')
    with pytest.raises(spec.ScenarioError, match='broken.yaml: not valid YAML'):
        library.load(str(bad))
    with pytest.raises(spec.ScenarioError, match='no such scenario; known: '):
        library.load('no_such_scenario')
    res = _demo('--scenarios', str(bad), '--out', str(tmp_path / 'o'), timeout=60)
    assert res.returncode == 2 and 'not valid YAML' in res.stderr


def test_a_bad_scenario_file_exits_2_before_any_output(tmp_path: pathlib.Path) -> None:
    for name, env in (('negative', 'stiffness: -500.0'),
                      ('schedule', 'stiffness: {type: steps, times: [0.5], values: [-5.0]}')):
        bad = tmp_path / f'{name}.yaml'
        bad.write_text(f'name: {name}\nduration: 1.0\nenvironment: {{{env}}}\n'
                       'variants: {a: {}}\nours: a\nbaseline: a\n')
        out = tmp_path / f'out_{name}'
        res = _demo('--scenarios', str(bad), '--out', str(out), timeout=60)
        assert res.returncode == 2, res.stderr
        assert res.stderr.count('\n') == 1 and str(bad) in res.stderr \
            and 'environment.stiffness' in res.stderr, res.stderr
        assert not out.exists()
    unstable = tmp_path / 'unstable.yaml'
    unstable.write_text('name: unstable\nduration: 1.0\nvariants: {a: {impedance_controller: '
                        '{M: 0.01}}}\nours: a\nbaseline: a\n')
    res = _demo('--scenarios', str(unstable), '--out', str(tmp_path / 'o'), timeout=60)
    assert res.returncode == 2 and res.stderr.count('\n') == 1, res.stderr
    assert f'{unstable}: variants.a: the nodes would refuse to start' in res.stderr
    assert not (tmp_path / 'o').exists()


def test_refusals_report_the_node_check() -> None:
    doc = _base()
    doc['nodes'] = {'impedance_controller': {'M': 0.01}}      # T B / M = 9: unstable
    sc = spec.parse(doc, 'x.yaml', 'x')
    reasons = spec.refusals(sc, 'a')
    assert reasons and reasons[0].startswith('impedance_controller: ') and 'T*B/M' in reasons[0]


# ------------------------------------------------------------------ synthetic bags
def _write_bag(path: pathlib.Path, t: np.ndarray, force: np.ndarray, fd: float,
               metrics: dict, earlier: tuple = ()) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from collab_joint_force.bag.storage import BagWriter
    from collab_joint_force.schemas.sim_bridge import TRUTH_FIELDS
    w = BagWriter(str(path))
    truth = w.create_topic('/sim_bridge/ground_truth', 'sensor_msgs/msg/JointState')
    des = w.create_topic('/desired_force', 'std_msgs/msg/Float64MultiArray')
    scen = w.create_topic('/scenario', 'std_msgs/msg/String')
    doc = {'name': 'synthetic', 'variant': 'v', 'role': 'ours', 'side': 1, 'threshold': 0.1,
           'metrics': metrics}
    for other in earlier:                   # latched /scenario messages of earlier runs
        w.write(scen, 0, serialize_message(String(data=json.dumps(other))))
    w.write(scen, 0, serialize_message(String(data=json.dumps(doc))))
    msg = JointState(name=list(TRUTH_FIELDS))
    for ti, fi in zip(t, force):
        ns = int(round(ti * 1e9))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        values = dict.fromkeys(TRUTH_FIELDS, 0.0)
        values.update(contact_force=fi, tau_ext=-fi, in_contact=float(fi > 0), kv=2000.0)
        msg.position = [values[k] for k in TRUTH_FIELDS]
        w.write(des, ns, serialize_message(Float64MultiArray(data=[fd])))
        w.write(truth, ns, serialize_message(msg))
    w.close()


def test_synthetic_step_response_bag_scores_its_known_answers(tmp_path: pathlib.Path) -> None:
    """A recorded second-order step response F(t) = Fd (1 - e^{-z w t'} sin(wd t' + phi) /
    sqrt(1 - z^2)), t' = t - 0.5: overshoot Fd exp(-pi z / sqrt(1 - z^2)), settling into the
    5 % band at the last crossing of the closed form."""
    zeta, wn, fd = 0.4, 25.0, 2.0
    t = np.round(np.arange(1, 1501) * 0.002, 6)
    tp = t - 0.5
    wd = wn * math.sqrt(1 - zeta ** 2)

    def closed(x: np.ndarray) -> np.ndarray:
        y = 1 - np.exp(-zeta * wn * x) * np.sin(wd * x + math.acos(zeta)) / math.sqrt(
            1 - zeta ** 2)
        return np.where(x > 0, fd * y, 0.0)
    force = closed(tp)
    metrics = {'overshoot': {}, 'settle_s': {}, 'ss_mean_abs_ef': {'window': [2.0, 3.0]},
               'peak_force': {}}
    _write_bag(tmp_path / 'bag', t, force, fd, metrics)
    res = score_bag(str(tmp_path / 'bag'))
    known = fd * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))      # 0.508 Nm
    assert res['metrics']['overshoot'] == pytest.approx(known, rel=2e-3)
    assert res['metrics']['peak_force'] == pytest.approx(fd + known, rel=1e-3)
    # the last time |F - Fd| = 0.1 Nm, by bisection on the closed form, from contact at the
    # first sample with F > 0 (t = 0.502)
    fine = np.arange(0.0, 2.0, 1e-6)
    out = np.abs(closed(fine) - fd) > 0.05 * fd
    last = fine[np.nonzero(out)[0][-1]]
    t_c = 0.502
    assert res['metrics']['settle_s'] == pytest.approx(last + 0.5 - t_c, abs=0.0021)
    assert res['metrics']['ss_mean_abs_ef'] < 1e-4


def test_processes_runs_do_not_leak_into_each_other(tmp_path: pathlib.Path) -> None:
    """Two --processes runs in a row: the second bag holds its own /scenario message only and
    one publisher of each driver topic (the first run's driver used to live on)."""
    from collab_joint_force.bag import Bag
    sc = tmp_path / 'leak.yaml'
    sc.write_text('name: leak\nduration: 0.5\ndesired_force: 1.0\n'
                  'environment: {stiffness: 2000.0}\nmetrics: {peak_force: {}}\n')
    res = _demo('--processes', '--scenarios', str(sc), '--no-plots', '--out',
                str(tmp_path / 'o'), timeout=240)
    assert res.returncode == 0, res.stdout + res.stderr
    for variant in ('adaptive', 'constant'):
        bag = Bag(str(tmp_path / 'o' / 'bags' / f'leak__{variant}'))
        docs = [json.loads(m.data[8:].rstrip(b'\x00').decode())
                for m in bag.messages(['/scenario'])]
        assert [d['variant'] for d in docs] == [variant]
        for topic in ('/desired_force', '/reference_position', '/scenario'):
            assert len(bag.topics[topic].offered_qos_profiles) == 1, (variant, topic)


def test_a_bag_with_disagreeing_scenario_messages_is_refused(tmp_path: pathlib.Path) -> None:
    t = np.round(np.arange(1, 501) * 0.002, 6)
    earlier = {'name': 'still_medium_0.8', 'variant': 'constant', 'metrics': {}}
    _write_bag(tmp_path / 'bag', t, np.zeros_like(t), 1.0, {'peak_force': {}}, (earlier,))
    res = _demo('score', str(tmp_path / 'bag'), timeout=60)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert '2 /scenario messages disagree (still_medium_0.8/constant, synthetic/v)' \
        in res.stderr
    _write_bag(tmp_path / 'same', t, np.zeros_like(t), 1.0, {'peak_force': {}})
    assert score_bag(str(tmp_path / 'same'))['metrics']['peak_force'] == 0.0


def test_score_cli_rejects_a_non_bag(tmp_path: pathlib.Path) -> None:
    (tmp_path / 'x.mcap').write_bytes(b'not an mcap file at all')
    res = _demo('score', str(tmp_path / 'x.mcap'), timeout=60)
    assert res.returncode == 2 and res.stderr.startswith('error: ')
    assert len(res.stderr.strip().splitlines()) == 1
    res = _demo('score', str(tmp_path / 'nothing'), timeout=60)
    assert res.returncode == 2 and 'no such bag' in res.stderr
