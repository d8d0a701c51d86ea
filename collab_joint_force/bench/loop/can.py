"""The closed loop over a CAN bus in separate processes, and the bus figures.

``python -m collab_joint_force.bench.loop.can [--bridge drive|sim] [--duration S] [--json]``

``drive``: ``drive_sim`` (the simulated CiA 402 joint) and ``drive_bridge`` on python-can's
``udp_multicast`` bus (separate processes, as with SocketCAN), with ``observer`` and
``impedance_controller`` over DDS; ``sim``: ``sim_bridge`` in wall mode at the SYNC rate in their
place, the same scenario. This process publishes the desired force and the free-motion reference
of ``still_medium_0.8`` (wall time), listens on the bus (frames and bits per cycle) and reads
the bridge's diagnostics (SYNC period error, SYNC to command received, missed cycles). The force
error is ``Fd - F`` with ``F`` the simulator's true contact force, mean of ``|ef|`` over the last
2 s. Every figure is measured; nothing is assumed.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional

import numpy as np

SCENARIO = 'still_medium_0.8'
ROOT = pathlib.Path(__file__).resolve().parents[3]
WATCHDOG = 0.05   # s: the controller's watchdog, on wall time (the scenario's 1 s is for lockstep)


def frame_bits(dlc: int) -> tuple:
    """(bits without stuffing, worst case with stuffing) of a CAN 2.0A data frame with ``dlc``
    data bytes, the 3-bit interframe space included (ISO 11898-1: 44 + 8 n bits + 3; at most
    (34 + 8 n - 1) / 4 stuff bits)."""
    base = 47 + 8 * dlc
    return base, base + (34 + 8 * dlc - 1) // 4


def _spawn(args: List[str], log: pathlib.Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED='1')
    with open(log, 'wb') as f:
        return subprocess.Popen([sys.executable, '-m'] + args, stdout=f,
                                stderr=subprocess.STDOUT, env=env)


def _wait_ready(proc: subprocess.Popen, log: pathlib.Path, line: str,
                timeout: float = 30.0) -> None:
    """Until ``line`` is in ``log`` (the slave must listen before the master's first SDO)."""
    deadline = time.monotonic() + timeout
    while line not in log.read_text(errors='replace'):
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f'{log.name}: not ready: {log.read_text(errors="replace")}')
        time.sleep(0.05)


def _params(work: pathlib.Path, node: str, params: Dict[str, Any]) -> List[str]:
    import yaml
    path = work / f'{node}.yaml'
    path.write_text(yaml.safe_dump({node: {'ros__parameters': params}}))
    return [f'collab_joint_force.nodes.{node}', '--ros-args', '--params-file', str(path)]


def _start(bridge: str, work: pathlib.Path, group: str, period: float) -> Dict[str, Any]:
    from collab_joint_force.scenarios import library
    sc = library.load(SCENARIO)
    p = sc.node_params('adaptive')
    p['impedance_controller']['watchdog_timeout'] = WATCHDOG
    b = p['sim_bridge']
    procs = {}
    if bridge == 'drive':
        procs['drive_sim'] = _spawn(
            ['collab_joint_force.drive.sim_drive', '--interface', 'udp_multicast', '--channel',
             group,
             '--node-id', '1', '--q0', str(b['q0']), '--surface-position',
             str(b['surface_position']), '--surface-stiffness', str(b['surface_stiffness']),
             '--truth-out', str(work / 'truth.npz')], work / 'drive_sim.log')
        _wait_ready(procs['drive_sim'], work / 'drive_sim.log', 'drive_sim: node 1 on')
        procs['drive_bridge'] = _spawn(_params(work, 'drive_bridge', {
            'interface': 'udp_multicast', 'channel': group, 'node_ids': [1],
            'sync_period': period}), work / 'drive_bridge.log')
    else:
        wall = {k: v for k, v in b.items() if k not in ('mode', 'lockstep_timeout')}
        procs['sim_bridge'] = _spawn(_params(work, 'sim_bridge', {
            **wall, 'mode': 'wall', 'rate': 1.0 / period}), work / 'sim_bridge.log')
    for node in ('observer', 'impedance_controller'):
        procs[node] = _spawn(_params(work, node, p[node]), work / f'{node}.log')
    return {'procs': procs, 'scenario': sc}


def _stop(procs: Dict[str, subprocess.Popen]) -> Dict[str, Optional[int]]:
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    codes = {}
    for name, proc in procs.items():
        try:
            codes[name] = proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[name] = proc.wait()
    return codes


class _Driver:
    """Desired force and reference out; joint states, commands, truth and diagnostics in."""

    def __init__(self, context: Any, sc: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        self.sc = sc
        self.node = Node('drive_loop_driver', context=context)
        self.states = 0
        self.commands = 0
        self.truth: List[tuple] = []
        self.diag: Dict[str, str] = {}
        self.t0: Optional[float] = None
        self.node.create_subscription(JointState, 'joint_states', self._on_state,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(Float64MultiArray, 'position_command', self._on_cmd,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self._on_truth,
                                      qos.STATE)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      qos.DIAGNOSTICS)
        self.fd_pub = self.node.create_publisher(Float64MultiArray, 'desired_force', qos.STATE)
        self.ref_pub = self.node.create_publisher(Float64MultiArray, 'reference_position',
                                                  qos.STATE)
        self.node.create_timer(0.01, self._publish)

    def _on_state(self, msg: Any) -> None:
        self.states += 1

    def _on_cmd(self, msg: Any) -> None:
        self.commands += 1

    def _on_truth(self, msg: Any) -> None:
        from collab_joint_force.schemas.sim_bridge import TRUTH_FIELDS
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.truth.append((t, msg.position[TRUTH_FIELDS.index('contact_force')]))

    def _on_diag(self, msg: Any) -> None:
        for s in msg.status:
            if s.name.startswith('drive_bridge'):
                self.diag = {kv.key: kv.value for kv in s.values}

    def _publish(self) -> None:
        from std_msgs.msg import Float64MultiArray
        if self.t0 is None:
            return
        t = time.monotonic() - self.t0
        self.fd_pub.publish(Float64MultiArray(data=[float(self.sc.desired_force(t))]))
        self.ref_pub.publish(Float64MultiArray(data=[float(self.sc.reference(t))]))


class _BusCounter:
    """Counts the frames on the bus (a third listener on udp_multicast)."""

    def __init__(self, group: str) -> None:
        import can
        self.bus = can.Bus(interface='udp_multicast', channel=group)
        self.frames = 0
        self.syncs = 0
        self.bits = 0
        self.bits_worst = 0
        self.counting = False
        self.notifier = can.Notifier(self.bus, [self._on], timeout=0.1)

    def _on(self, msg: Any) -> None:
        if self.counting:
            self.syncs += msg.arbitration_id == 0x80
            base, worst = frame_bits(msg.dlc)
            self.frames += 1
            self.bits += base
            self.bits_worst += worst

    def close(self) -> None:
        self.notifier.stop()
        self.bus.shutdown()


def run_loop(bridge: str = 'drive', duration: float = 10.0, period: float = 0.002,
             work: Optional[pathlib.Path] = None) -> Dict[str, Any]:
    """Run the loop; return the figures (see the module docstring)."""
    import rclpy
    from collab_joint_force.nodes.runtime import make_executor
    work = pathlib.Path(work or tempfile.mkdtemp(prefix=f'drive_loop_{bridge}_'))
    work.mkdir(parents=True, exist_ok=True)
    group = f'239.74.{random.randint(1, 254)}.{random.randint(1, 254)}'
    counter = _BusCounter(group) if bridge == 'drive' else None
    started = _start(bridge, work, group, period)
    procs = started['procs']
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    driver = _Driver(context, started['scenario'])
    ex = make_executor('events', context=context)
    ex.add_node(driver.node)
    out: Dict[str, Any] = {'bridge': bridge, 'duration_s': duration, 'work': str(work)}
    try:
        deadline = time.monotonic() + 60.0

        def ready() -> bool:   # the loop runs and (drive) the bridge's counters are in
            return driver.commands >= 50 and (bridge != 'drive' or 'syncs' in driver.diag)
        while not ready() and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            if any(p.poll() is not None for p in procs.values()):
                break
        if not ready():
            raise RuntimeError(f'the loop did not start; logs in {work}')
        driver.t0 = time.monotonic()
        states0, diag0 = driver.states, dict(driver.diag)
        if counter is not None:
            counter.counting = True
        end = driver.t0 + duration
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        if counter is not None:
            counter.counting = False
        elapsed = time.monotonic() - driver.t0
        states = driver.states - states0
        last = time.monotonic() + 1.5        # one more diagnostics message, covering the run
        while time.monotonic() < last:
            ex.spin_once(timeout_sec=0.05)
        out['joint_states_hz'] = states / elapsed
        out['diagnostics'] = dict(driver.diag)
        for key in ('syncs', 'missed_cycles', 'late_cycles'):   # over the run (+- 1 s)
            if key in driver.diag and key in diag0:
                out[f'{key}_in_run'] = int(driver.diag[key]) - int(diag0[key])
        if counter is not None:
            cycles = max(counter.syncs, 1)
            out['frames_per_cycle'] = counter.frames / cycles
            out['bits_per_cycle'] = counter.bits / cycles
            out['bits_per_cycle_worst'] = counter.bits_worst / cycles
            out['bus_load_1mbit'] = counter.bits_worst / elapsed / 1e6
            out['syncs_per_s'] = counter.syncs / elapsed
    finally:
        codes = _stop(procs)
        if counter is not None:
            counter.close()
        ex.shutdown()
        driver.node.destroy_node()
        context.try_shutdown()
    out['exit_codes'] = codes
    if bridge == 'drive':
        truth = np.load(work / 'truth.npz')
        t, force = truth['t'], truth['contact_force']
    else:
        a = np.asarray(driver.truth, dtype=float).reshape(-1, 2)
        t, force = a[:, 0], a[:, 1]
    fd = float(started['scenario'].desired_force(duration))
    window = t >= t[-1] - 2.0 if len(t) else t
    out['ss_mean_abs_ef'] = float(np.mean(np.abs(fd - force[window]))) if len(t) else np.nan
    out['max_force'] = float(np.max(force)) if len(t) else np.nan
    return out


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='drive_loop', description=__doc__.splitlines()[0])
    parser.add_argument('--bridge', choices=('drive', 'sim'), default='drive')
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    out = run_loop(args.bridge, args.duration)
    print(json.dumps(out, indent=None if args.json else 2, default=str))
    return 0


if __name__ == '__main__':
    sys.exit(main())
