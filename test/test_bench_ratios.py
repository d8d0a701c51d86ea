"""The benchmark's arithmetic: median over windows and the ratios to the same run's floor."""

from __future__ import annotations

from collab_joint_force.bench.__main__ import add_vs_floor
from collab_joint_force.bench.loop.run import median_figures


def test_median_over_windows_numeric_fields_and_breakdown_of_the_median_window() -> None:
    runs = [{'miss_ratio': 0.03, 'latency_p99_s': 0.004, 'breakdown_us': 'a', 'ticks': 10},
            {'miss_ratio': 0.01, 'latency_p99_s': 0.001, 'breakdown_us': 'b', 'ticks': 30},
            {'miss_ratio': 0.02, 'latency_p99_s': 0.002, 'breakdown_us': 'c', 'ticks': 20}]
    m = median_figures(runs)
    assert m['miss_ratio'] == 0.02 and m['latency_p99_s'] == 0.002 and m['ticks'] == 20
    assert m['breakdown_us'] == 'c'
    assert [w['miss_ratio'] for w in m['windows']] == [0.03, 0.01, 0.02]


def test_vs_floor_divides_by_the_rosfloor_of_the_same_rate() -> None:
    res = {'3proc_500hz': {'miss_ratio': 0.004, 'latency_p99_s': 0.0013},
           'composed1_500hz': {'miss_ratio': 0.0, 'latency_p99_s': 0.0005},
           'composed1_1000hz': {'miss_ratio': 0.01, 'latency_p99_s': 0.001},
           'rosfloor_500hz': {'miss_ratio': 0.002, 'latency_p99_s': 0.001},
           'rosfloor_1000hz': {'miss_ratio': 0.0, 'latency_p99_s': 0.0008}}
    add_vs_floor(res)
    assert res['3proc_500hz']['vs_floor']['miss_ratio'] == 2.0
    assert res['3proc_500hz']['vs_floor']['latency_p99'] == 1.3
    assert res['composed1_500hz']['vs_floor']['miss_ratio'] == 0.0
    # the floor missed nothing, ours did: no finite ratio
    assert res['composed1_1000hz']['vs_floor']['miss_ratio'] is None
    assert res['composed1_1000hz']['vs_floor']['latency_p99'] == 1.25
    assert 'vs_floor' not in res['rosfloor_500hz']
