"""The loop benchmark runs and writes every key of the contract (no timing is judged here)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from collab_joint_force.bench.__main__ import CONTRACT_CONFIGS

FIELDS = ('rate_ratio', 'miss_ratio', 'period_err_p99_s', 'latency_p50_s', 'latency_p99_s',
          'latency_max_s', 'cpu_percent')


def test_quick_bench_writes_the_contract(tmp_path):
    out = tmp_path / 'bench.json'
    cmd = [sys.executable, '-m', 'collab_joint_force.bench', '--quick', '--rates', '1000',
           '--kinds', '3proc,1proc,floor,composed2,composed1,rosfloor',
           '--seconds', '0.5', '--warmup', '1.5',
           '--core-steps', '20', '--domain-id', os.environ['ROS_DOMAIN_ID'], '--out', str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    rep = json.loads(out.read_text())
    for key in ('configs', 'recorder_loss_1khz', 'replay_speed_x', 'core_us_per_step',
                'machine'):
        assert key in rep, key
    assert set(CONTRACT_CONFIGS) <= set(rep['configs'])
    for name in ('3proc_1000hz', '1proc_1000hz', 'floor_1000hz', 'composed2_1000hz',
                 'composed1_1000hz'):
        cfg = rep['configs'][name]
        assert 'error' not in cfg, cfg
        for field in FIELDS:
            assert field in cfg, (name, field)
        assert cfg['ticks'] > 0 and cfg['latency_p50_s'] is not None, (name, cfg)
        assert set(cfg['vs_floor']) >= {'miss_ratio', 'latency_p99'}, (name, cfg)
    assert rep['extra_configs']['rosfloor_1000hz']['ticks'] > 0
    assert set(rep['node_us_per_cycle']) == {'observer', 'controller', 'bridge'}
    assert rep['node_us_per_cycle']['observer']['callback'] > 0
    assert set(rep['core_us_per_step']) == {'1', '7'}
    for n in ('1', '7'):
        assert rep['core_us_per_step'][n]['observer'] > 0
        assert rep['core_us_per_step'][n]['controller'] > 0
    assert '3proc_1000hz' in p.stdout      # the table is printed


def test_arm_node_bench_times_every_node() -> None:
    """``bench.arm_nodes`` (issue 26, item 6) on a short run: every node's callbacks timed,
    the process's CPU at least their sum, and the rate bound derived from them."""
    from collab_joint_force.bench.arm_nodes import arm_node_costs
    res = arm_node_costs(seconds=0.2)
    assert res['cycles'] >= 90
    for k in ('bridge', 'observer', 'controller'):
        assert res[k] > 0.0, res
    assert res['process'] >= 0.9 * (res['bridge'] + res['observer'] + res['controller']), res
    assert abs(res['max_rate_hz'] * res['controller_side_with_overhead'] - 1e6) < 1.0
