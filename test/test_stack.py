"""The composed executable ``stack``: names, parameters, remapping and the closed loop in one
process, and the executable itself started, seen on the graph and stopped with SIGINT."""

from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Any, List

import numpy as np
import pytest
import yaml

from conftest import REPO, spin_future, spin_until

ALL = ['sim_bridge', 'observer', 'impedance_controller']
BUILT = ['observer', 'impedance_controller', 'sim_bridge']     # the order build() uses


def _params_file(path: pathlib.Path, sections: dict) -> str:
    path.write_text(yaml.safe_dump({n: {'ros__parameters': p} for n, p in sections.items()}))
    return str(path)


def _compose(ctx: Any, names: List[str]) -> List[Any]:
    from collab_joint_force.nodes.stack import build
    return build(argparse.Namespace(nodes=names, decode='cdr'), context=ctx)


def _teardown(executor: Any, nodes: List[Any]) -> None:
    added = executor.get_nodes()
    for node in nodes:
        if node in added:
            executor.remove_node(node)
        node.destroy_node()


def test_default_is_observer_and_controller() -> None:
    from collab_joint_force.nodes.stack import DEFAULT_NODES, node_order
    assert list(DEFAULT_NODES) == ['observer', 'impedance_controller']
    assert node_order(['impedance_controller', 'observer', 'observer']) == list(DEFAULT_NODES)
    assert node_order(['drive_bridge', 'observer']) == ['observer', 'drive_bridge']


def test_params_file_sections_and_p_scoping(tmp_path: pathlib.Path) -> None:
    """Node-name sections go to their node only, ``/**`` and ``-p`` to every node declaring
    the name (``expected_period``: observer and controller), ignored by the others."""
    import rclpy
    f = _params_file(tmp_path / 'p.yaml', {'observer': {'Ka': 3000.0},
                                           'impedance_controller': {'M': 1.5},
                                           '/**': {'joint_names': ['joint1']}})
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['stack', '--ros-args', '--params-file', f,
                                  '-p', 'expected_period:=0.001', '-p', 'Kb:=0.03'])
    nodes: List[Any] = []
    try:
        nodes = _compose(ctx, ALL)
        obs, ctrl, bridge = nodes
        assert [n.get_name() for n in nodes] == BUILT
        assert obs.params['Ka'] == 3000.0 and obs.params['Kb'] == 0.03
        assert ctrl.params['M'] == 1.5
        assert obs.params['expected_period'] == ctrl.params['expected_period'] == 0.001
        assert not ctrl.has_parameter('Ka') and not bridge.has_parameter('expected_period')
    finally:
        for node in nodes:
            node.destroy_node()
        ctx.try_shutdown()


def test_rejected_parameters_name_the_node(tmp_path: pathlib.Path) -> None:
    import rclpy

    from collab_joint_force.params import ConfigError
    f = _params_file(tmp_path / 'bad.yaml', {'impedance_controller': {'M': -1.0}})
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['stack', '--ros-args', '--params-file', f])
    try:
        with pytest.raises(ConfigError, match='^impedance_controller: .*M'):
            _compose(ctx, ALL)
    finally:
        ctx.try_shutdown()


def test_graph_names_parameter_service_and_scoped_remap() -> None:
    """The composed nodes are on the graph under their own names, their parameter services
    answer (``ros2 param set /observer Ka 8000.0``), a node-scoped remap changes one node."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    import rclpy

    from collab_joint_force.nodes.runtime import make_executor
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['stack', '--ros-args', '-r',
                                  'observer:joint_states:=/js_observer'])
    ex = make_executor('events', context=ctx)
    nodes: List[Any] = []
    tool = Node('param_tool', context=ctx, use_global_arguments=False)
    try:
        nodes = _compose(ctx, ['observer', 'impedance_controller'])
        for node in nodes + [tool]:
            ex.add_node(node)
        assert spin_until(ex, lambda: {'observer', 'impedance_controller'}
                          <= set(tool.get_node_names()), 10.0)
        obs, ctrl = nodes
        js_subs = {i.node_name for i in tool.get_subscriptions_info_by_topic('/joint_states')}
        alt = {i.node_name for i in tool.get_subscriptions_info_by_topic('/js_observer')}
        assert js_subs == {'impedance_controller'} and alt == {'observer'}
        client = AsyncParameterClient(tool, 'observer')
        assert spin_until(ex, client.services_are_ready, 10.0)
        res = spin_future(ex, client.set_parameters([Parameter('Ka', value=8000.0)]), 10.0)
        assert all(r.successful for r in res.results)
        assert obs.params['Ka'] == 8000.0 and np.all(obs.core.params.Ka == 8000.0)
        res = spin_future(ex, AsyncParameterClient(tool, 'impedance_controller')
                          .set_parameters([Parameter('B', value=50.0)]), 10.0)
        assert all(r.successful for r in res.results) and ctrl.params['B'] == 50.0
    finally:
        _teardown(ex, nodes + [tool])
        ex.shutdown()
        ctx.try_shutdown()


def test_loop_closes_in_lockstep(tmp_path: pathlib.Path) -> None:
    """All three composed on one executor: the lockstep bridge only advances on commands, so
    steps counted by the bridge are commands computed by the composed controller."""
    import rclpy

    from collab_joint_force.nodes.runtime import make_executor
    f = _params_file(tmp_path / 'p.yaml', {
        'sim_bridge': {'mode': 'lockstep', 'lockstep_timeout': 5.0},
        'observer': {'use_sim_time': True}, 'impedance_controller': {'use_sim_time': True}})
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['stack', '--ros-args', '--params-file', f])
    ex = make_executor('events', context=ctx)
    nodes: List[Any] = []
    try:
        nodes = _compose(ctx, ALL)
        obs, ctrl, bridge = nodes
        for node in nodes:
            ex.add_node(node)
        assert spin_until(ex, lambda: bridge.steps >= 200, 30.0), (bridge.steps, ctrl.cycles)
        assert ctrl.cycles >= 150 and bridge.commands >= 150, (ctrl.cycles, bridge.commands)
        assert obs._received >= 150
    finally:
        _teardown(ex, nodes)
        ex.shutdown()
        ctx.try_shutdown()


def test_stack_executable_starts_and_stops_on_sigint(tmp_path: pathlib.Path, context: Any,
                                                     executor: Any) -> None:
    """``python -m collab_joint_force.nodes.stack`` with all three nodes, each renamed by a
    node-scoped remap: every node is seen on the graph, SIGINT exits 0 within 2 s."""
    from rclpy.node import Node
    tag = f'_{os.getpid()}'
    want = {n + tag for n in ALL}
    remaps = [a for n in ALL for a in ('-r', f'{n}:__node:={n}{tag}')]
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED='1')
    proc = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.nodes.stack',
                             '--nodes', *ALL, '--ros-args', *remaps], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Node('stack_probe', context=context)
    executor.add_node(probe)
    try:
        seen = spin_until(executor, lambda: want <= set(probe.get_node_names()) or
                          proc.poll() is not None, timeout=20.0)
        assert proc.poll() is None, f'stack exited early:\n{proc.communicate()[0]}'
        assert seen, f'not on the graph: {want - set(probe.get_node_names())}'
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        try:
            out, _ = proc.communicate(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            pytest.fail(f'stack did not exit within 2 s of SIGINT:\n{out}')
        assert proc.returncode == 0, f'exit code {proc.returncode}:\n{out}'
        assert time.monotonic() - t0 < 2.0
        assert 'Traceback' not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.remove_node(probe)
        probe.destroy_node()


def _start_with_profile(profile: pathlib.Path) -> subprocess.CompletedProcess:
    code = ('import rclpy; rclpy.init(); n = rclpy.create_node("profile_check"); '
            'n.destroy_node(); rclpy.shutdown()')
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile),
               FASTDDS_DEFAULT_PROFILES_FILE=str(profile))
    return subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, timeout=60)


def test_shipped_dds_profile_parses(tmp_path: pathlib.Path) -> None:
    """Fast DDS loads the shipped profile without a parser error; the same check catches a
    broken copy (Fast DDS only logs a bad profile and carries on with its defaults)."""
    shipped = REPO / 'collab_joint_force' / 'config' / 'fastdds_low_latency.xml'
    ok = _start_with_profile(shipped)
    assert ok.returncode == 0 and 'XMLPARSER' not in ok.stderr + ok.stdout, ok.stderr
    broken = tmp_path / 'broken.xml'
    broken.write_text(shipped.read_text().replace('<kind>SYNCHRONOUS</kind>',
                                                  '<kind>NEVER</kind>'))
    bad = _start_with_profile(broken)
    assert 'XMLPARSER' in bad.stderr + bad.stdout


@pytest.fixture
def drive_bus() -> Any:
    """A virtual CAN bus with the simulated CiA 402 drive (node id 7) on it."""
    import uuid

    import canopen

    from collab_joint_force.drive.sim_drive import DriveSim, make_plant
    channel = f'h15s-{uuid.uuid4().hex[:8]}'
    net = canopen.Network()
    net.NOTIFIER_CYCLE = 0.1
    net.connect(interface='virtual', channel=channel)
    sim = DriveSim(net, 7, make_plant(0.25, 0.3, 0.0))
    try:
        yield channel
    finally:
        sim.close()
        net.disconnect()


def _drive_context(tmp_path: pathlib.Path, channel: str, node_id: int, timeout: float) -> Any:
    import rclpy
    f = _params_file(tmp_path / 'drive.yaml', {'drive_bridge': {
        'interface': 'virtual', 'channel': channel, 'node_ids': [node_id],
        'sdo_timeout': timeout}})
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['stack', '--ros-args', '--params-file', f])
    return ctx


def test_drive_bridge_composes_and_closes_the_loop(tmp_path: pathlib.Path,
                                                   drive_bus: str) -> None:
    """The CANopen bridge composed with the observer and the controller: the drive's joint
    states reach the observer, the controller's commands go back to the drive."""
    from collab_joint_force.nodes.runtime import make_executor
    ctx = _drive_context(tmp_path, drive_bus, 7, 1.0)
    ex = make_executor('events', context=ctx)
    nodes: List[Any] = []
    try:
        nodes = _compose(ctx, ['drive_bridge', 'observer', 'impedance_controller'])
        obs, ctrl, drive = nodes
        assert drive.get_name() == 'drive_bridge'
        for node in nodes:
            ex.add_node(node)
        assert spin_until(ex, lambda: ctrl.cycles >= 50, 20.0), (drive.published, ctrl.cycles)
        assert obs._received >= 50 and len(drive.latency) > 0
    finally:
        drive_nodes = [n for n in nodes if hasattr(n, 'close')]
        for node in drive_nodes:
            node.close()            # disable the drive, release the bus
        _teardown(ex, nodes)
        ex.shutdown()
        ctx.try_shutdown()


def test_drive_bridge_bring_up_failure_is_one_error_naming_it(tmp_path: pathlib.Path,
                                                              drive_bus: str) -> None:
    from collab_joint_force.params import ConfigError
    ctx = _drive_context(tmp_path, drive_bus, 9, 0.05)     # no drive answers at node id 9
    try:
        with pytest.raises(ConfigError, match='^drive_bridge: bring-up failed'):
            _compose(ctx, ['drive_bridge', 'observer'])
    finally:
        ctx.try_shutdown()
