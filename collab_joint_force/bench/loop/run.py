"""The loop as deployed, timed (``make bench``: :mod:`collab_joint_force.bench` runs it).

Runs ``sim_bridge`` (wall clock, rate R), ``observer`` and ``impedance_controller``

* ``3proc``: as three processes over DDS on localhost,
* ``1proc``: as three nodes of one process on one executor (the probe's own composition),
* ``composed2``: the bridge alone, observer + controller composed by the ``stack`` executable
  (two processes),
* ``composed1``: all three composed by the ``stack`` executable (one process),
* ``floor``: the same three-process loop in plain Python, no ROS (:mod:`.floor`),
* ``rosfloor`` (extra): the three hops over rclpy with no work (:mod:`.ros_floor`),

at R = 500 Hz and 1 kHz, each for ``windows`` (3) consecutive windows of ``--seconds`` (10)
after ``--warmup`` (4 s), on the idle machine and with a second process burning one core
(``loaded``); each figure is the median over the windows. The nodes are the real
classes with a few timestamps added (:mod:`.probe`); the figures are :mod:`.stats`.
The composed configurations run the ``stack`` executable's ``main`` with those classes,
parameters through ``--params-file`` sections as a user passes them.
Then, if the recorder is there, the three-process loop at 1 kHz once more with
``nodes.recorder`` recording it (``recorder_loss_1khz``: joint states and commands the
recorder missed), and ``bag tool reprocess`` over that bag (``replay_speed_x``).
CPU per process is utime + stime from ``/proc/<pid>/stat`` over the window.
Each run uses ``ROS_DOMAIN_ID`` = ``--domain-id`` (default 87) and localhost discovery.
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.bench.loop.stats import cpu_ticks, loop_figures

ROOT = pathlib.Path(__file__).resolve().parents[3]
KINDS = ('3proc', '1proc', 'floor', 'composed2', 'composed1')      # the contract's
EXTRA_KINDS = ('rosfloor',)              # informative: the loop's hops over rclpy, no work
ROLES = ('observer', 'controller', 'bridge')        # start order: consumers first
CLK_TCK = os.sysconf('SC_CLK_TCK')


def child_env(domain: int) -> Dict[str, str]:
    env = dict(os.environ)
    env['PYTHONPATH'] = str(ROOT) + (os.pathsep + env['PYTHONPATH']
                                     if env.get('PYTHONPATH') else '')
    env['PYTHONUNBUFFERED'] = '1'
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('AMENT_PREFIX_PATH', str(pathlib.Path(sys.prefix)))
    return env


class Group:
    """Child processes started here, stopped here (SIGINT, then SIGKILL after a grace)."""

    def __init__(self, env: Dict[str, str], logs: pathlib.Path) -> None:
        self.env, self.logs = env, logs
        self.procs: Dict[str, subprocess.Popen] = {}
        logs.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, cmd: List[str]) -> subprocess.Popen:
        with open(self.logs / f'{name}.log', 'wb') as log:
            p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=self.env)
        self.procs[name] = p
        return p

    def stop(self, names: Optional[Sequence[str]] = None, grace: float = 10.0) -> None:
        names = list(self.procs) if names is None else list(names)
        for n in names:
            if self.procs[n].poll() is None:
                self.procs[n].send_signal(signal.SIGINT)
        deadline = time.monotonic() + grace
        for n in names:
            try:
                self.procs[n].wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.procs[n].kill()
                self.procs[n].wait()

    def dead(self) -> List[str]:
        return [n for n, p in self.procs.items() if p.poll() is not None]


def _windows(group: Group, names: Sequence[str], warmup: float, seconds: float,
             count: int = 1) -> List[Tuple[int, int, Dict[str, Optional[float]]]]:
    """Sleep the warm-up, then time ``count`` consecutive windows of ``seconds``: each
    (t0, t1, CPU % per process)."""
    time.sleep(warmup)
    out = []
    for _ in range(max(1, count)):
        c0 = {n: cpu_ticks(group.procs[n].pid) for n in names}
        w0, t0 = time.monotonic(), time.time_ns()
        time.sleep(seconds)
        c1 = {n: cpu_ticks(group.procs[n].pid) for n in names}
        wall, t1 = time.monotonic() - w0, time.time_ns()
        out.append((t0, t1, {n: (None if c0[n] is None or c1[n] is None
                                 else round(100.0 * (c1[n] - c0[n]) / CLK_TCK / wall, 1))
                             for n in names}))
    return out


def median_figures(runs: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Per-window figures -> one set: the median of each numeric field over the windows;
    anything else (the latency breakdown) from the window of median miss ratio."""
    if len(runs) == 1:
        return dict(runs[0])
    order = sorted(range(len(runs)), key=lambda i: runs[i].get('miss_ratio') or 0.0)
    out = dict(runs[order[len(order) // 2]])
    for key, value in out.items():
        vals = [r.get(key) for r in runs]
        if isinstance(value, (int, float)) and not isinstance(value, bool) and \
                all(isinstance(v, (int, float)) for v in vals):
            out[key] = float(np.median(vals))
    keep = ('miss_ratio', 'latency_p99_period', 'rate_ratio')
    out['windows'] = [{k: r.get(k) for k in keep} for r in runs]
    return out


def _stack_cmd(nodes: Sequence[str], out: pathlib.Path, params: pathlib.Path,
               node_opts: Sequence[str]) -> List[str]:
    return [sys.executable, '-m', 'collab_joint_force.bench.loop.probe', '--stack', '--out',
            str(out), *node_opts, '--nodes', *nodes, '--ros-args', '--params-file',
            str(params)]


def _stack_params(path: pathlib.Path, rate: float) -> pathlib.Path:
    """The composed runs' parameters, node-name sections as a user writes them."""
    import yaml
    sections = {'sim_bridge': {'mode': 'wall', 'rate': float(rate)},
                'observer': {'expected_period': 1.0 / rate},
                'impedance_controller': {'expected_period': 1.0 / rate}}
    path.write_text(yaml.safe_dump({n: {'ros__parameters': p} for n, p in sections.items()}))
    return path


def _probe_cmd(roles: Sequence[str], rate: float, out: pathlib.Path, node_opts: Sequence[str]
               ) -> List[str]:
    return [sys.executable, '-m', 'collab_joint_force.bench.loop.probe', '--roles',
            ','.join(roles), '--rate', str(rate), '--out', str(out), *node_opts]


def run_config(kind: str, rate: float, work: pathlib.Path, domain: int, warmup: float,
               seconds: float, node_opts: Sequence[str] = (),
               recorder: Optional[pathlib.Path] = None, windows: int = 1,
               env: Optional[Dict[str, str]] = None) -> Dict[str, Any]:
    """One configuration; the figures of :func:`loop_figures` (median over ``windows``)
    plus CPU and machine load. ``env`` is added to the children's environment."""
    name = f'{kind}_{int(rate)}hz' + ('_rec' if recorder else '')
    run_dir = work / name
    run_dir.mkdir(parents=True, exist_ok=True)
    group = Group(dict(child_env(domain), **(env or {})), run_dir)
    load_before = os.getloadavg()
    files: List[pathlib.Path] = []
    try:
        if recorder is not None:
            group.start('recorder', [sys.executable, '-m', 'collab_joint_force.nodes.recorder',
                                     '-o', str(recorder), '/joint_states',
                                     '/external_torque', '/position_command'])
            time.sleep(2.0)
        if kind in ('floor', 'rosfloor'):
            module = 'floor' if kind == 'floor' else 'ros_floor'
            extra = ['--dir', str(run_dir)] if kind == 'floor' else []
            for role in ('relay1', 'relay2', 'bridge'):
                out = run_dir / f'{role}.npz'
                files.append(out)
                group.start(role, [sys.executable, '-m', f'collab_joint_force.bench.loop.{module}',
                                   '--role', role, '--rate', str(rate), '--out', str(out),
                                   *extra, *node_opts])
                time.sleep(0.2)
        elif kind in ('composed1', 'composed2'):
            params = _stack_params(run_dir / 'params.yaml', rate)
            files.append(run_dir / 'stack.npz')
            group.start('stack', _stack_cmd(('observer', 'impedance_controller') if
                                            kind == 'composed2' else
                                            ('sim_bridge', 'observer', 'impedance_controller'),
                                            files[-1], params, node_opts))
            if kind == 'composed2':
                time.sleep(0.2)
                files.append(run_dir / 'bridge.npz')
                group.start('bridge', _probe_cmd(('bridge',), rate, files[-1], node_opts))
        elif kind == '1proc':
            files.append(run_dir / 'all.npz')
            group.start('all', _probe_cmd(('bridge', 'observer', 'controller'), rate,
                                          files[-1], node_opts))
        else:
            for role in ROLES:
                files.append(run_dir / f'{role}.npz')
                group.start(role, _probe_cmd((role,), rate, files[-1], node_opts))
        loop = [n for n in group.procs if n != 'recorder']
        spans = _windows(group, list(group.procs), warmup, seconds, windows)
        died = group.dead()
        order = ['bridge', 'relay1', 'relay2', 'all', 'stack', 'observer', 'controller']
        group.stop([n for n in order if n in loop])
        if recorder is not None:
            time.sleep(1.0)
            group.stop(['recorder'], grace=30.0)
    finally:
        group.stop()
    rec: Dict[str, np.ndarray] = {}
    for f in files:
        if f.exists():
            with np.load(f) as d:
                rec.update({k: d[k] for k in d.files})
    if 'bridge.tick' not in rec:
        raise RuntimeError(f'{name}: no timestamps (logs in {run_dir}); died early: {died}')
    runs = []
    for t0, t1, cpu in spans:
        r = loop_figures(rec, rate, t0, t1)
        r['cpu_by_process'] = {n: cpu[n] for n in loop}
        r['cpu_percent'] = round(sum(v for n, v in cpu.items() if n in loop and v is not None),
                                 1)
        runs.append(r)
    res = median_figures(runs)
    t0, t1, cpu = spans[0][0], spans[-1][1], spans[-1][2]
    if recorder is not None:
        res['cpu_recorder'] = cpu.get('recorder')
        res['recorder'] = recorder_loss(recorder, rec, t0, t1)
    res['loadavg_before'] = [round(x, 2) for x in load_before]
    res['loadavg_after'] = [round(x, 2) for x in os.getloadavg()]
    res['died_early'] = died
    return res


def recorder_loss(bag: pathlib.Path, rec: Dict[str, np.ndarray], t0: int, t1: int
                  ) -> Dict[str, Any]:
    """Messages of the window the recorder missed, per topic, matched exactly.

    ``joint_states`` / ``external_torque`` by their stamps; ``position_command`` by the probe's
    sequence number in ``layout.data_offset`` (CDR bytes 8-12, after the empty dim list).
    """
    from collab_joint_force.bag.storage import Bag
    seen: Dict[str, List[int]] = {'/joint_states': [], '/external_torque': [],
                                  '/position_command': []}
    for m in Bag(str(bag)).messages(list(seen)):
        d = m.data
        if m.topic == '/position_command':
            seen[m.topic].append(int.from_bytes(d[8:12], 'little'))
        else:
            sec = int.from_bytes(d[4:8], 'little', signed=True)
            seen[m.topic].append(sec * 1_000_000_000 + int.from_bytes(d[8:12], 'little'))
    tick = rec['bridge.tick']
    in_win = tick[(tick >= t0) & (tick < t1)]
    obs = rec['observer.out_key']
    ctrl_out = rec['controller.out']
    sent = {'/joint_states': in_win, '/external_torque': obs[(obs >= t0) & (obs < t1)],
            '/position_command': np.nonzero((ctrl_out >= t0) & (ctrl_out < t1))[0]}
    out: Dict[str, Any] = {}
    for topic, want in sent.items():
        got = np.isin(want, np.asarray(seen[topic], dtype=np.int64))
        out[topic] = {'published': int(len(want)), 'recorded': int(got.sum()),
                      'loss': 1.0 - float(got.mean()) if len(want) else None}
    losses = [v['loss'] for v in out.values() if v['loss'] is not None]
    out['loss'] = max(losses) if losses else None
    return out


def replay_speed(bag: pathlib.Path, work: pathlib.Path, env: Dict[str, str]
                 ) -> Tuple[Optional[float], str]:
    """``bag tool reprocess`` over ``bag``: (multiple of real time, note)."""
    import json
    tool = ROOT / 'collab_joint_force' / 'bag' / 'tool.py'
    if not tool.exists():
        return None, 'collab_joint_force/replay/tool.py not present'
    out = work / 'reprocessed'
    if out.exists():    # the bench's own output of an earlier run (the tool never overwrites)
        import shutil
        shutil.rmtree(out)
    p = subprocess.run([sys.executable, '-m', 'collab_joint_force.replay.tool', 'reprocess',
                        str(bag), str(out), '--json'], capture_output=True, text=True,
                       env=env, timeout=600)
    if p.returncode != 0:
        return None, f'reprocess failed ({p.returncode}): {p.stderr.strip()[-300:]}'
    try:
        rep = json.loads(p.stdout)
        return round(float(rep['speed_x_realtime']), 1), (
            f"bag tool reprocess (observer stage): {rep.get('inputs')} messages, "
            f"{rep.get('wall_time_s', 0):.2f} s wall")
    except (ValueError, KeyError) as exc:
        return None, f'reprocess output not understood: {exc}'


def recorder_available() -> bool:
    return (ROOT / 'collab_joint_force' / 'nodes' / 'recorder.py').exists()


class Burner:
    """A second process burning one core for the ``loaded`` condition."""

    def __enter__(self) -> 'Burner':
        self.p = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
        time.sleep(0.5)
        return self

    def __exit__(self, *exc: Any) -> None:
        self.p.kill()
        self.p.wait()
