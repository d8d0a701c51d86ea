"""The drive_bridge node in-process against the simulated drive on python-can's virtual bus.

Topics as sim_bridge's (joint_states, position_command, /diagnostics), the services, faults in
diagnostics, heartbeat loss stopping joint_states, the shutdown on close(), and bad inputs as a
real process: one line on stderr, exit code 2.
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import Any, Iterator, List
import uuid

import pytest

from conftest import REPO, spin_future, spin_until

NODE = 7


@pytest.fixture
def bus() -> Iterator[Any]:
    """(channel, DriveSim) on a fresh virtual bus."""
    import canopen
    from collab_joint_force.drive.sim_drive import DriveSim, make_plant
    channel = f'h14n-{uuid.uuid4().hex[:8]}'
    net = canopen.Network()
    net.NOTIFIER_CYCLE = 0.1
    net.connect(interface='virtual', channel=channel)
    sim = DriveSim(net, NODE, make_plant(0.25, 0.3, 0.0))
    try:
        yield channel, sim
    finally:
        sim.close()
        net.disconnect()


def _bridge(context: Any, channel: str, **overrides: Any) -> Any:
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.drive_bridge import DriveBridge
    params = dict(interface='virtual', channel=channel, node_ids=[NODE], sdo_timeout=1.0)
    params.update(overrides)
    return DriveBridge(context=context,
                       parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


class _Probe:
    def __init__(self, context: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from collab_joint_force import qos
        self.node = Node('drive_probe', context=context)
        self.states: List[Any] = []
        self.diags: List[Any] = []
        self.node.create_subscription(JointState, 'joint_states', self.states.append,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append,
                                      qos.DIAGNOSTICS)
        self.cmd = self.node.create_publisher(Float64MultiArray, 'position_command',
                                              qos.CONTROL_PUB)
        self.srv = {name: self.node.create_client(Trigger, f'drive_bridge/{name}')
                    for name in ('recover', 'enable', 'disable')}

    def command(self, q: float) -> None:
        from std_msgs.msg import Float64MultiArray
        self.cmd.publish(Float64MultiArray(data=[q]))

    def call(self, executor: Any, name: str) -> Any:
        from std_srvs.srv import Trigger
        client = self.srv[name]
        assert spin_until(executor, client.service_is_ready, 5.0)
        return spin_future(executor, client.call_async(Trigger.Request()))


@pytest.fixture
def rig(context: Any, executor: Any, bus: Any) -> Iterator[Any]:
    channel, sim = bus
    bridge = _bridge(context, channel)
    probe = _Probe(context)
    executor.add_node(bridge)
    executor.add_node(probe.node)
    try:
        yield bridge, probe, sim
    finally:
        bridge.close()
        bridge.destroy_node()
        probe.node.destroy_node()


def test_joint_states_follow_commands(rig: Any, executor: Any) -> None:
    bridge, probe, sim = rig
    assert spin_until(executor, lambda: len(probe.states) > 20, 5.0)
    msg = probe.states[-1]
    assert msg.name == ['joint1']
    assert abs(msg.position[0] - 0.25) < 1e-3
    truth = sim.plant.truth()
    assert abs(msg.effort[0] - truth.tau_j) < 0.1      # dual-encoder torque, gravity load

    def near() -> bool:
        probe.command(0.27)
        return abs(probe.states[-1].position[0] - 0.27) < 2e-3
    assert spin_until(executor, near, 5.0), probe.states[-1].position
    assert sim.error_code == 0 and sim.max_target_jump < 0.05


def test_disable_enable_and_fault_recover_services(rig: Any, executor: Any) -> None:
    from collab_joint_force.drive import cia402
    bridge, probe, sim = rig
    axis = bridge.master.joints[0].axis
    assert spin_until(executor, lambda: axis.enabled, 5.0)
    assert probe.call(executor, 'disable').success
    assert spin_until(executor, lambda: sim.state == cia402.SWITCH_ON_DISABLED, 2.0)
    assert probe.call(executor, 'enable').success
    assert spin_until(executor, lambda: axis.enabled, 2.0)
    sim.inject_fault(0x7305)

    def error_diag() -> bool:
        return any(s.level == b'\x02' and '0x7305' in s.message
                   for d in probe.diags[-3:] for s in d.status)
    assert spin_until(executor, error_diag, 4.0), [d.status[0].message for d in probe.diags]
    res = probe.call(executor, 'recover')
    assert res.success, res.message
    assert spin_until(executor, lambda: axis.enabled, 2.0)
    assert sim.error_code == 0


def test_heartbeat_loss_stops_joint_states_and_diagnostics_error(rig: Any,
                                                                 executor: Any) -> None:
    bridge, probe, sim = rig
    assert spin_until(executor, lambda: len(probe.states) > 5, 5.0)
    sim.stop_heartbeat()
    assert spin_until(executor, lambda: bridge.master.joints[0].lost, 2.0)
    n = len(probe.states)
    spin_until(executor, lambda: False, 0.2)
    assert len(probe.states) <= n + 1              # at most one in flight
    assert spin_until(executor, lambda: any(
        s.level == b'\x02' and 'heartbeat lost' in s.message
        for d in probe.diags[-2:] for s in d.status), 3.0)


def test_close_runs_the_shutdown_sequence(context: Any, executor: Any, bus: Any) -> None:
    channel, sim = bus
    bridge = _bridge(context, channel)
    try:
        master = bridge.master
        assert master.wait(master.all_enabled, 3.0)
        bridge.close()
        names = [e for _, e in master.events]
        assert names[-3:] == ['quick stop', 'disable voltage', 'NMT pre-operational']
        first = next(t for t, e in master.events if e == 'quick stop')
        assert master.events[-1][0] - first < 0.1
    finally:
        bridge.destroy_node()


def _run_bridge(*params: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    args = [sys.executable, '-m', 'collab_joint_force.nodes.drive_bridge', '--ros-args']
    for p in params:
        args += ['-p', p]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize('params, expected', [
    (('interface:=virtual', "channel:=''"), 'interface and channel must be set'),
    (('interface:=virtual', 'channel:=h14-nobody', 'sdo_timeout:=0.05', 'node_ids:=[3]'),
     'node 3: object 0x1000:0 (device type): no answer'),
    (('interface:=virtual', 'channel:=h14-x', f'eds:={__file__}'), 'does not parse'),
    (('node_ids:=[0]',), 'drive_bridge: parameter node_ids: 0 is outside its range [1, 127]'),
    (('node_ids:=[3, 4]', 'joint_names:=[a, b]', 'gear_ratio:=[100.0, 50.0, 20.0]'),
     'gear_ratio has 3 values: give 1 (every joint) or 2'),
])
def test_bad_input_one_line_exit_2(params: tuple, expected: str) -> None:
    proc = _run_bridge(*params)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and expected in lines[0], proc.stderr


def _lines(proc: subprocess.Popen) -> Any:
    """A queue of ``proc``'s output lines, filled by a reader thread."""
    import queue
    import threading
    q: Any = queue.Queue()

    def pump() -> None:
        for line in proc.stdout:
            q.put(line.rstrip('\n'))
    threading.Thread(target=pump, daemon=True).start()
    return q


def _until(q: Any, text: str, timeout: float) -> str:
    import queue
    import time
    deadline = time.monotonic() + timeout
    while True:
        try:
            line = q.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            raise AssertionError(f'{text!r} not seen within {timeout} s') from None
        if text in line:
            return line


def test_sigint_of_the_process_stops_the_drive_within_100_ms() -> None:
    """drive_sim and drive_bridge as processes on udp_multicast; the sim prints each
    transition with its CLOCK_MONOTONIC time (system-wide), so the sequence is timed from
    the signal to the drive's NMT pre-operational as the drive saw it."""
    import random
    import signal
    import time
    group = f'239.74.{random.randint(1, 254)}.{random.randint(1, 254)}'
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    sim = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.drive.sim_drive',
                            '--interface', 'udp_multicast', '--channel', group],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    bridge = None
    try:
        out = _lines(sim)
        _until(out, 'drive_sim: node 1 on', 30.0)
        bridge = subprocess.Popen(
            [sys.executable, '-m', 'collab_joint_force.nodes.drive_bridge', '--ros-args',
             '-p', 'interface:=udp_multicast', '-p', f'channel:={group}'],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
        _until(out, 'SWITCHED ON -> OPERATION ENABLED', 30.0)
        time.sleep(0.3)    # let it run some cycles (no predicate: it is the steady state)
        t_signal = time.monotonic()
        bridge.send_signal(signal.SIGINT)
        quick = _until(out, 'OPERATION ENABLED -> QUICK STOP ACTIVE', 2.0)
        disabled = _until(out, 'QUICK STOP ACTIVE -> SWITCH ON DISABLED', 2.0)
        preop = _until(out, 'NMT PRE-OPERATIONAL', 2.0)
        assert bridge.wait(timeout=10.0) == 0, bridge.stderr.read()
        times = [float(line.split()[0]) for line in (quick, disabled, preop)]
        assert times == sorted(times)
        print(f'SIGINT to NMT pre-operational: {(times[-1] - t_signal) * 1e3:.1f} ms')
        assert times[-1] - t_signal < 0.1, f'{(times[-1] - t_signal) * 1e3:.0f} ms'
    finally:
        for proc in (bridge, sim):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


@pytest.mark.parametrize('sim_args, expected', [
    (['--refuse-mode'], 'node 1: object 0x6060:0 (modes of operation) refused'),
    (['--omit', '0x60E4'], 'node 1: object 0x60E4:1 (additional position actual value'),
])
def test_drive_refusing_bad_input_one_line_exit_2(sim_args: list, expected: str) -> None:
    import random
    import signal
    group = f'239.74.{random.randint(1, 254)}.{random.randint(1, 254)}'
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    sim = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.drive.sim_drive',
                            '--interface', 'udp_multicast', '--channel', group, *sim_args],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        out = _lines(sim)
        _until(out, 'drive_sim: node 1 on', 30.0)
        proc = _run_bridge('interface:=udp_multicast', f'channel:={group}', 'sdo_timeout:=1.0')
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 2, proc.stderr
        assert len(lines) == 1 and expected in lines[0], proc.stderr
        assert all('->' not in line for line in list(out.queue)), 'the drive was moved'
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=10.0)


def test_validate_whole_configuration() -> None:
    from collab_joint_force.drive.bringup import interpolation_period
    from collab_joint_force.schemas.drive_bridge import SCHEMA, validate
    from collab_joint_force.params import defaults
    cfg = defaults(SCHEMA)
    assert validate(cfg) == []
    assert 'repeat' in validate({**cfg, 'node_ids': [2, 2], 'joint_names': ['a', 'b']})[0]
    assert 'one entry per joint' in validate({**cfg, 'node_ids': [2, 3]})[0]
    assert 'polarity' in validate({**cfg, 'polarity': [0]})[0]
    two = {**cfg, 'node_ids': [2, 3], 'joint_names': ['a', 'b'], 'q_min': [0.0, 1.0],
           'q_max': [0.5]}
    assert validate(two) == ['q_min 1 must be below q_max 0.5 rad (joint 2)']
    assert 'heartbeat_timeout' in validate({**cfg, 'heartbeat_timeout': 0.01})[0]
    assert interpolation_period(0.002) == (2, -3)
    assert interpolation_period(0.0005) == (5, -4)
    with pytest.raises(ValueError):
        interpolation_period(0.00012345)
