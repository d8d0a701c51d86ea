"""``python -m collab_joint_force.bench``: the whole benchmark, one command (``make bench``).

Runs :mod:`.loop.run` (3proc / 1proc / floor / composed2 / composed1 and the rosfloor at
500 Hz and 1 kHz, idle and loaded, then the recorder at 1 kHz and the bag replay),
:mod:`.core_cost` and :mod:`.node_cost`, prints the tables and writes
``out/bench/bench.json``::

    {"configs": {"<kind>_500hz" | "<kind>_1000hz": {"rate_ratio", "miss_ratio",
                 "period_err_p99_s", "latency_p50_s", "latency_p99_s", "latency_max_s",
                 "cpu_percent", "vs_floor", "windows", ...more}},
     "configs_loaded": {same keys, with one core burnt},
     "configs_dds_profile": {same keys, the shipped Fast DDS profile on (--dds-profile ab)},
     "recorder_loss_1khz", "replay_speed_x", "core_us_per_step": {"1": {...}, "7": {...}},
     "node_us_per_cycle": {"observer" | "controller" | "bridge": {part: us}}, "machine": {...}}

``vs_floor`` = {"miss_ratio", "latency_p99"}: this config's figure over the bare-rclpy
three-hop loop's (``rosfloor``, same rate, same condition, same run; 1.0 when both missed
nothing, null when only the floor did). Each figure is the median of ``--windows`` (3)
consecutive windows of ``--seconds`` (10 s).

``configs`` is the idle machine (or the loaded one when only ``--load`` ran); each config also
carries period error p50 / max, latency as a fraction of the period, CPU per process, a
latency breakdown per leg of the loop and the load average around it.
``--quick``: 2 s windows, 500 Hz and 1 kHz, idle only, no recorder (a smoke run).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import sys
import time
from typing import Any, Dict, List, Optional

from collab_joint_force.bench.loop import run as lb
from collab_joint_force.bench.core_cost import core_costs, format_costs
from collab_joint_force.bench.node_cost import format_node_costs, node_costs

CONTRACT_CONFIGS = [f'{k}_{r}hz' for k in lb.KINDS for r in (500, 1000)]
DDS_PROFILE = lb.ROOT / 'collab_joint_force' / 'config' / 'fastdds_low_latency.xml'
#: what enables the shipped profile (both names: Fast DDS 2 reads the first, 3 the second)
DDS_ENV = {'FASTRTPS_DEFAULT_PROFILES_FILE': str(DDS_PROFILE),
           'FASTDDS_DEFAULT_PROFILES_FILE': str(DDS_PROFILE)}


def _ratio(ours: Optional[float], floor: Optional[float]) -> Optional[float]:
    if ours is None or floor is None:
        return None
    if floor == 0.0:
        return 1.0 if ours == 0.0 else None
    return round(ours / floor, 3)


def add_vs_floor(results: Dict[str, Dict[str, Any]]) -> None:
    """``vs_floor`` of every config against the rosfloor of its rate in ``results``."""
    for name, r in results.items():
        kind, rate = name.rsplit('_', 1)
        floor = results.get(f'rosfloor_{rate}')
        if r is None or 'error' in r or kind == 'rosfloor' or not floor or 'error' in floor:
            continue
        r['vs_floor'] = {'miss_ratio': _ratio(r['miss_ratio'], floor['miss_ratio']),
                         'latency_p99': _ratio(r['latency_p99_s'], floor['latency_p99_s']),
                         'floor_miss_ratio': floor['miss_ratio'],
                         'floor_latency_p99_s': floor['latency_p99_s']}


def machine(conditions: List[str]) -> Dict[str, Any]:
    cpu = ''
    try:
        with open('/proc/cpuinfo') as f:
            cpu = next((ln.split(':', 1)[1].strip() for ln in f if ln.startswith('model name')),
                       '')
    except OSError:
        pass
    try:
        from importlib.metadata import version
        rclpy_v = version('ros-jazzy-rclpy')
    except Exception:   # noqa: BLE001 - informative only
        rclpy_v = 'unknown'
    return {'date': datetime.datetime.now().astimezone().isoformat(timespec='seconds'),
            'host': platform.node(), 'kernel': platform.release(), 'cpu': cpu,
            'cpus': os.cpu_count(), 'python': platform.python_version(), 'rclpy': rclpy_v,
            'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
            'loadavg_start': [round(x, 2) for x in os.getloadavg()],
            'conditions': conditions, 'load': 'loaded = a second process burning one core'}


def fmt(v: Optional[float], scale: float = 1.0, digits: int = 1) -> str:
    return '-' if v is None else f'{v * scale:.{digits}f}'


def table(results: Dict[str, Dict[str, Any]], title: str) -> str:
    head = (f"{title:<16} {'rate':>6} {'miss%':>6} {'perr p50':>8} {'p99':>6} {'max':>7} "
            f"{'lat p50':>7} {'p99':>6} {'max':>7} {'p99/T':>6} {'CPU%':>6} {'xfl miss':>8} "
            f"{'p99':>5}  per process")
    lines = [head, '-' * len(head)]
    for name, r in results.items():
        if r is None:
            continue
        if 'error' in r:
            lines.append(f'{name:<16} error: {r["error"]}')
            continue
        per = ' '.join(f'{k[:4]}={v}' for k, v in r.get('cpu_by_process', {}).items())
        vs = r.get('vs_floor') or {}
        lines.append(
            f"{name:<16} {fmt(r['rate_ratio'], 1, 4):>6} {fmt(r['miss_ratio'], 100, 2):>6} "
            f"{fmt(r['period_err_p50_s'], 1e6, 0):>8} {fmt(r['period_err_p99_s'], 1e6, 0):>6} "
            f"{fmt(r['period_err_max_s'], 1e6, 0):>7} {fmt(r['latency_p50_s'], 1e6, 0):>7} "
            f"{fmt(r['latency_p99_s'], 1e6, 0):>6} {fmt(r['latency_max_s'], 1e6, 0):>7} "
            f"{fmt(r['latency_p99_period'], 1, 2):>6} {fmt(r['cpu_percent']):>6} "
            f"{fmt(vs.get('miss_ratio'), 1, 2):>8} {fmt(vs.get('latency_p99'), 1, 2):>5}  {per}")
    lines.append('(period error and latency in us; miss% = deadline misses; CPU% summed '
                 'over the loop processes; xfl = over the rosfloor of the same run)')
    return '\n'.join(lines)


def run_condition(ns: argparse.Namespace, loaded: bool, work: pathlib.Path
                  ) -> Dict[str, Dict[str, Dict[str, Any]]]:
    """Every kind at every rate; with ``--dds-profile ab`` each config twice in a row, off
    then on. Returns {'plain' | 'dds': {config: figures}}."""
    variants = {'off': [('plain', None)], 'on': [('dds', DDS_ENV)],
                'ab': [('plain', None), ('dds', DDS_ENV)]}[ns.dds_profile]
    out: Dict[str, Dict[str, Dict[str, Any]]] = {v: {} for v, _ in variants}
    cond = 'loaded' if loaded else 'idle'
    for kind in ns.kinds:
        for rate in ns.rates:
            name = f'{kind}_{int(rate)}hz'
            for variant, env in variants:
                print(f"[bench] {cond} {name}{' +dds profile' if env else ''} ...", flush=True)
                try:
                    out[variant][name] = lb.run_config(
                        kind, rate, work / (cond + ('_dds' if env else '')), ns.domain_id,
                        ns.warmup, ns.seconds, ns.node_opt, windows=ns.windows, env=env)
                except Exception as exc:   # noqa: BLE001 - reported in the table and JSON
                    out[variant][name] = {'error': str(exc)}
    for res in out.values():
        add_vs_floor(res)
    return out


def print_report(report: Dict[str, Any], results: Dict[str, Dict[str, Dict[str, Any]]],
                 out_path: pathlib.Path) -> None:
    """The tables of a bench run: the loop configs, the recorder run, the costs."""
    print()
    for cond, by_variant in results.items():
        for variant, res in by_variant.items():
            print(table(res, cond + (' +dds' if variant == 'dds' else '')))
            print()
    if 'recorder_run' in report:
        print(table({'3proc_1000hz+rec': report['recorder_run']}, 'with recorder'))
    print(f"recorder loss at 1 kHz: {report['recorder_loss_1khz']} "
          f"({report.get('recorder_note', '')})")
    print(f"replay speed: {report['replay_speed_x']}x real time ({report.get('replay_note')})")
    print('\ncore cost per step [us]:')
    print(format_costs(report['core_us_per_step']))
    print('node cost per cycle [us]:')
    print(format_node_costs(report['node_us_per_cycle']))
    m = report['machine']
    print(f"\nmachine: {m['cpu']} x{m['cpus']}, {m['kernel']}, load {m['loadavg_start']} -> "
          f"{m['loadavg_end']}, {m['date']}; written {out_path}")


def parse_args(argv: Optional[List[str]] = None) -> argparse.Namespace:
    """The command line (``--quick`` already applied; rates and kinds as lists)."""
    ap = argparse.ArgumentParser(prog='python -m collab_joint_force.bench',
                                 description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='length of a window [s]')
    ap.add_argument('--windows', type=int, default=3,
                    help='consecutive windows per config, figures = their median')
    ap.add_argument('--dds-profile', choices=('off', 'on', 'ab'), default='ab',
                    help='the shipped Fast DDS profile: off, on, or ab = each config without '
                    'then with it (default: ab)')
    ap.add_argument('--warmup', type=float, default=4.0, help='warm-up per config [s]')
    ap.add_argument('--quick', action='store_true', help='2 s windows, idle only, no recorder')
    ap.add_argument('--load', action='store_true', help='only the loaded machine')
    ap.add_argument('--idle', action='store_true', help='only the idle machine')
    ap.add_argument('--rates', default='500,1000', help='comma-separated [Hz]')
    ap.add_argument('--kinds', default=','.join(lb.KINDS + lb.EXTRA_KINDS),
                    help=','.join(lb.KINDS + lb.EXTRA_KINDS) + ' (the rosfloor is what '
                    'vs_floor divides by)')
    ap.add_argument('--no-recorder', action='store_true', help='skip the recorder run')
    ap.add_argument('--node-opt', action='append', default=[], metavar='OPT',
                    help='extra option for every loop process (e.g. --executor=single)')
    ap.add_argument('--domain-id', type=int, default=int(os.environ.get('CJF_BENCH_DOMAIN',
                                                                        '87')))
    ap.add_argument('--out', default='out/bench/bench.json')
    ap.add_argument('--core-steps', type=int, default=5000)
    ap.add_argument('--node-cycles', type=int, default=2000)
    ns = ap.parse_args(argv)
    if ns.quick:
        ns.seconds, ns.warmup, ns.idle, ns.no_recorder = 2.0, 2.0, True, True
        ns.windows, ns.dds_profile = 1, 'off'
        ns.core_steps = min(ns.core_steps, 500)
        ns.node_cycles = min(ns.node_cycles, 200)
    ns.rates = [float(r) for r in ns.rates.split(',') if r]
    ns.kinds = [k for k in ns.kinds.split(',') if k]
    return ns


def file_configs(report: Dict[str, Any], results: Dict[str, Dict[str, Dict[str, Any]]],
                 dds_profile: str) -> None:
    """The loop runs into ``report``: ``configs`` (the contract's kinds) and ``extra_configs``
    (the rest), suffixed ``_dds_profile`` for the profile's runs of an A/B and ``_loaded`` for
    the loaded machine when the idle one ran too; every contract key present (null: not run)."""
    def split(res: Dict[str, Dict[str, Any]], suffix: str) -> None:
        report['configs' + suffix] = {k: v for k, v in res.items()
                                      if k.rsplit('_', 1)[0] in lb.KINDS}
        report['extra_configs' + suffix] = {k: v for k, v in res.items()
                                            if k.rsplit('_', 1)[0] not in lb.KINDS}
    for cond, by_variant in results.items():
        # only --load ran: it fills the contract's configs
        suffix = '' if cond == 'idle' or 'idle' not in results else '_' + cond
        for variant, res in by_variant.items():
            if variant == 'plain' or dds_profile == 'on':
                split(res, suffix)
            else:
                split(res, '_dds_profile' + suffix)
    for key in [k for k in report if k.startswith('configs')]:
        for name in CONTRACT_CONFIGS:     # every key of the contract; null = not run
            report[key].setdefault(name, None)


def recorder_run(report: Dict[str, Any], ns: argparse.Namespace, work: pathlib.Path) -> None:
    """The three-process loop at 1 kHz with the recorder, then the replay speed of its bag,
    into ``report`` (or why not)."""
    report['recorder_loss_1khz'] = None
    report['replay_speed_x'] = None
    if ns.no_recorder or not lb.recorder_available():
        report['recorder_note'] = ('skipped (--no-recorder)' if ns.no_recorder
                                   else 'collab_joint_force/nodes/recorder.py not present')
        report['replay_note'] = 'needs the recorder run'
        return
    print('[bench] 3proc_1000hz with the recorder ...', flush=True)
    bag = work / 'recorder' / 'bag'
    if bag.exists():
        import shutil
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)
    try:
        r = lb.run_config('3proc', 1000.0, work / 'recorder', ns.domain_id, ns.warmup,
                          ns.seconds, ns.node_opt, recorder=bag)
        report['recorder_loss_1khz'] = r['recorder']['loss']
        report['recorder_run'] = r
        speed, note = lb.replay_speed(bag, work / 'recorder', lb.child_env(ns.domain_id))
        report['replay_speed_x'], report['replay_note'] = speed, note
    except Exception as exc:   # noqa: BLE001 - reported in the JSON
        report['recorder_note'] = f'recorder run failed: {exc}'
        report['replay_note'] = 'needs the recorder run'


def main(argv: Optional[List[str]] = None) -> int:
    ns = parse_args(argv)
    out_path = pathlib.Path(ns.out)
    work = out_path.parent / 'runs'
    conditions = ['loaded'] if ns.load else (['idle'] if ns.idle else ['idle', 'loaded'])
    report: Dict[str, Any] = {'machine': machine(conditions)}
    t_start = time.monotonic()
    results: Dict[str, Dict[str, Dict[str, Any]]] = {}
    for cond in conditions:
        if cond == 'loaded':
            with lb.Burner():
                results[cond] = run_condition(ns, True, work)
        else:
            results[cond] = run_condition(ns, False, work)
    file_configs(report, results, ns.dds_profile)
    recorder_run(report, ns, work)
    print('[bench] core costs ...', flush=True)
    report['core_us_per_step'] = core_costs(ns.core_steps)
    print('[bench] node costs per cycle ...', flush=True)
    report['node_us_per_cycle'] = node_costs(ns.node_cycles)
    report['machine']['loadavg_end'] = [round(x, 2) for x in os.getloadavg()]
    report['machine']['bench_wall_s'] = round(time.monotonic() - t_start, 1)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(report, indent=2, default=float) + '\n')
    print_report(report, results, out_path)
    return 0


if __name__ == '__main__':
    sys.exit(main())
