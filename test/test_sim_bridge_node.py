"""The sim_bridge node in-process: rate, following commands, contact torque, runtime parameters."""

from __future__ import annotations

import math

from conftest import spin_future, spin_until


def _bridge(context: object, **overrides: object):
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.sim_bridge import SimBridge
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return SimBridge(context=context, parameter_overrides=params)


class _Probe:
    """A node recording joint states and ground truth, able to publish position commands."""

    def __init__(self, context: object) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        self.node = Node('bridge_probe', context=context)
        self.states: list = []
        self.truth: list = []
        self.node.create_subscription(JointState, 'joint_states', self.states.append,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self.truth.append,
                                      qos.STATE)
        self.cmd = self.node.create_publisher(Float64MultiArray, 'position_command',
                                              qos.CONTROL_PUB)

    def command(self, q: float) -> None:
        from std_msgs.msg import Float64MultiArray
        self.cmd.publish(Float64MultiArray(data=[q]))

    def field(self, name: str) -> float:
        from collab_joint_force.schemas.sim_bridge import TRUTH_FIELDS
        return self.truth[-1].position[TRUTH_FIELDS.index(name)]


def test_wall_mode_publishes_at_rate(context: object, executor: object) -> None:
    from collab_joint_force.conversions import stamp_to_sec
    bridge = _bridge(context, rate=200.0)
    probe = _Probe(context)
    executor.add_node(bridge)
    executor.add_node(probe.node)
    assert spin_until(executor, lambda: len(probe.states) >= 60, timeout=10.0)
    stamps = [stamp_to_sec(m.header.stamp) for m in probe.states[-50:]]
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    # the bridge's timer is 200 Hz; DDS delivery may drop a sample, not add one
    assert 150.0 < rate < 210.0, f'measured {rate:.1f} Hz for 200 Hz'
    msg = probe.states[-1]
    assert msg.name == ['joint1'] and len(msg.position) == len(msg.effort) == 1
    assert all(math.isfinite(v) for v in (*msg.position, *msg.velocity, *msg.effort))


def test_lockstep_follows_command_and_reports_contact(context: object, executor: object) -> None:
    bridge = _bridge(context, mode='lockstep', surface_position=0.1,
                     surface_stiffness=10000.0, lockstep_timeout=0.01)
    probe = _Probe(context)
    executor.add_node(bridge)
    executor.add_node(probe.node)
    # free motion: command 0.05 rad, short of the surface at 0.1 rad
    assert spin_until(executor, lambda: len(probe.states) > 0, timeout=5.0)
    target = 0.05
    n0 = len(probe.states)

    def settled() -> bool:
        probe.command(target)
        return len(probe.states) > n0 + 500 and bool(probe.truth)
    assert spin_until(executor, settled, timeout=30.0)
    assert abs(probe.states[-1].position[0] - target) < 2e-3
    assert probe.field('contact_force') == 0.0
    # 0.1 rad into a 10000 N/m surface at 0.25 m: the joint presses, contact torque reported
    target = 0.104
    n1 = len(probe.states)

    def pressed() -> bool:
        probe.command(target)
        return len(probe.states) > n1 + 1000
    assert spin_until(executor, pressed, timeout=30.0)
    k_joint = 10000.0 * 0.25 ** 2
    force = probe.field('contact_force')
    assert force > 0.5, f'contact force {force} Nm'
    pen = probe.field('penetration')
    assert abs(force - k_joint * pen) < 1e-6 + 0.01 * force
    # the measured effort carries the contact torque (against gravity's G(q) as well)
    assert probe.field('in_contact') == 1.0


def test_runtime_parameters_validated(context: object, executor: object) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    bridge = _bridge(context, mode='lockstep')
    executor.add_node(bridge)
    from rclpy.node import Node
    client_node = Node('param_client', context=context)
    executor.add_node(client_node)
    client = AsyncParameterClient(client_node, 'sim_bridge')
    assert spin_until(executor, lambda: client.services_are_ready(), timeout=10.0)
    res = spin_future(executor, client.set_parameters(
        [Parameter('disturbance', value='{type: nope}')]))
    assert not res.results[0].successful and 'unknown type' in res.results[0].reason
    res = spin_future(executor, client.set_parameters(
        [Parameter('surface_stiffness', value=5e7)]))
    assert not res.results[0].successful, 'a too-stiff surface must be refused'
    assert 'stiff' in res.results[0].reason, res.results[0].reason
    assert bridge.params['surface_stiffness'] == 10000.0
    res = spin_future(executor, client.set_parameters_atomically(
        [Parameter('surface_stiffness', value=2000.0), Parameter('rate', value=1000.0)]))
    assert not res.result.successful and 'read-only' in res.result.reason
    assert bridge.params['surface_stiffness'] == 10000.0
    res = spin_future(executor, client.set_parameters(
        [Parameter('surface_stiffness', value=2000.0),
         Parameter('disturbance', value='{type: paper_eq15}')]))
    assert all(r.successful for r in res.results)
    assert bridge.plant.truth().kv == 2000.0


def test_bad_position_commands_never_reach_the_servo(context: object, executor: object) -> None:
    from std_msgs.msg import Float64MultiArray
    bridge = _bridge(context, mode='lockstep', lockstep_timeout=0.01, q_min=-1.0, q_max=1.0)
    probe = _Probe(context)
    executor.add_node(bridge)
    executor.add_node(probe.node)
    assert spin_until(executor, lambda: probe.cmd.get_subscription_count() > 0, timeout=5.0)
    probe.command(0.2)
    assert spin_until(executor, lambda: bridge.q_cmd == 0.2, timeout=5.0)
    for bad in ([math.nan], [math.inf], [0.1, 0.2], []):
        probe.cmd.publish(Float64MultiArray(data=bad))
        spin_until(executor, lambda: False, timeout=0.1)
        assert bridge.q_cmd == 0.2, f'{bad} changed the command'
    assert bridge._bad.count >= 4
    probe.command(5.0)
    assert spin_until(executor, lambda: bridge.q_cmd == 1.0, timeout=5.0), 'not clamped'
    assert bridge.clamped >= 1
    n = len(probe.states)
    assert spin_until(executor, lambda: len(probe.states) > n + 20, timeout=5.0)
    assert all(math.isfinite(m.position[0]) for m in probe.states)


def test_paused_lockstep_publishes_nothing_until_unpaused(context: object,
                                                          executor: object) -> None:
    """Started paused (as the demo's --processes starts it): no state, no step, until
    ``paused:=false`` arrives through the parameter service; then it steps from t = 0."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from collab_joint_force.conversions import stamp_to_sec
    bridge = _bridge(context, mode='lockstep', lockstep_timeout=0.01, paused=True)
    probe = _Probe(context)
    client_node = Node('param_client', context=context)
    for n in (bridge, probe.node, client_node):
        executor.add_node(n)
    client = AsyncParameterClient(client_node, 'sim_bridge')
    assert spin_until(executor, lambda: client.services_are_ready(), timeout=10.0)
    spin_until(executor, lambda: bool(probe.states), timeout=0.5)
    assert not probe.states and bridge.steps == 0 and bridge.plant.t == 0.0
    # its diagnostics say it is paused and who it has matched (what --processes waits for)
    from collab_joint_force.scenarios.processes import BridgeDiagnostics
    diag = BridgeDiagnostics(client_node)
    assert spin_until(executor, lambda: bool(diag.values), timeout=5.0)
    assert diag.values['paused'] == 'True' and diag.values['joint_states_subscribers'] == '1'
    assert diag.missing(0) == [] and diag.missing(1) == ['joint_states has 1 of 2 subscribers']
    res = spin_future(executor, client.set_parameters([Parameter('paused', value=False)]))
    assert res.results[0].successful
    assert spin_until(executor, lambda: len(probe.states) >= 20, timeout=10.0)
    assert stamp_to_sec(probe.states[0].header.stamp) == 0.002, 'the first step is lost'
    # paused again mid-run: the plant stops even though commands keep coming
    res = spin_future(executor, client.set_parameters([Parameter('paused', value=True)]))
    assert res.results[0].successful
    steps = bridge.steps

    def commanding() -> bool:
        probe.command(0.01)
        return False
    spin_until(executor, commanding, timeout=0.3)
    assert bridge.steps == steps


def test_paused_wall_mode_keeps_publishing_the_frozen_state(context: object,
                                                            executor: object) -> None:
    import time
    from rclpy.parameter import Parameter
    bridge = _bridge(context, rate=200.0)
    probe = _Probe(context)
    executor.add_node(bridge)
    executor.add_node(probe.node)
    assert spin_until(executor, lambda: len(probe.states) >= 10, timeout=10.0)
    bridge.set_parameters([Parameter('paused', value=True)])
    frozen = bridge.plant.t
    n = len(probe.states)
    assert spin_until(executor, lambda: len(probe.states) >= n + 40, timeout=10.0)
    assert bridge.plant.t == frozen, 'the plant advanced while paused'
    t0 = time.monotonic()
    bridge.set_parameters([Parameter('paused', value=False)])
    n = len(probe.states)
    assert spin_until(executor, lambda: len(probe.states) >= n + 20, timeout=10.0)
    # unpaused it follows the wall clock from the unpause on: no catch-up step for the 0.2 s
    # it was frozen (that step would be 10 periods, 0.05 s)
    assert frozen < bridge.plant.t <= frozen + time.monotonic() - t0 + 0.01
