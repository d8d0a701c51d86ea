"""The observer node's ~/identify, continuous mode, model-error diagnostics and refusals, and
the bridge's stated torque resolution (issue 13), in-process."""

from __future__ import annotations

import math

import pytest

from conftest import spin_future, spin_until

TRUE = (1.5, 0.05, 0.02)
WRONG = {'load_mass': 1.8, 'friction_coulomb': 0.065, 'friction_viscous': 0.026}


def _observer(context: object, **overrides: object):
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.observer import ObserverNode
    return ObserverNode(context=context,
                        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


class _Motion:
    """Publishes the joint states of a rigid link following a sweep with the true load and
    friction (exact model: tau = M q'' + G + Fc tanh(q'/0.01) + Fv q')."""

    def __init__(self, context: object) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rcl_interfaces.msg import ParameterEvent
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from collab_joint_force import qos
        self.node = Node('motion_feed', context=context)
        self.pub = self.node.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.out: list = []
        self.diag: list = []
        self.events: list = []
        self.node.create_subscription(JointState, 'external_torque', self.out.append,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diag.append,
                                      qos.DIAGNOSTICS)
        self.node.create_subscription(ParameterEvent, '/parameter_events', self.events.append,
                                      10)
        self.t = 0.0

    def send(self) -> None:
        from sensor_msgs.msg import JointState
        from collab_joint_force.conversions import fill_joint_state
        self.t += 0.002
        w1, w2 = 2 * math.pi * 0.25, 2 * math.pi * 0.05
        t = self.t
        q = 0.3 * math.sin(w1 * t) + 0.4 * math.sin(w2 * t)
        qd = 0.3 * w1 * math.cos(w1 * t) + 0.4 * w2 * math.cos(w2 * t)
        qdd = -0.3 * w1 ** 2 * math.sin(w1 * t) - 0.4 * w2 ** 2 * math.sin(w2 * t)
        m, L, g = TRUE[0], 0.25, 9.81
        tau = (m * L * L * qdd + m * g * L * math.cos(q) + TRUE[1] * math.tanh(qd / 0.01)
               + TRUE[2] * qd)
        self.pub.publish(fill_joint_state(JointState(), t, ['joint1'], [q], [qd], [tau]))

    def run(self, executor: object, seconds: float) -> None:
        n = int(round(seconds / 0.002))
        start, sent = len(self.out), [0]

        def done() -> bool:
            while sent[0] < n and len(self.out) >= start + sent[0]:
                self.send()
                sent[0] += 1
            return len(self.out) >= start + n
        assert spin_until(executor, done, timeout=60.0), f'{len(self.out) - start} of {n}'

    def diagnostics(self, executor: object, key: str) -> dict:
        start = len(self.diag)

        def got() -> bool:
            return any(key in {kv.key for kv in m.status[0].values} for m in self.diag[start:])
        assert spin_until(executor, got, timeout=5.0), f'no /diagnostics with {key}'
        msg = [m for m in self.diag[start:] if key in {kv.key for kv in m.status[0].values}][-1]
        st = msg.status[0]
        return {'level': st.level[0] if isinstance(st.level, bytes) else st.level,
                'message': st.message, **{kv.key: kv.value for kv in st.values}}


def _identify(executor: object, feed: _Motion):
    from std_srvs.srv import Trigger
    cli = feed.node.create_client(Trigger, '/observer/identify')
    assert spin_until(executor, lambda: cli.service_is_ready(), timeout=5.0)
    return spin_future(executor, cli.call_async(Trigger.Request()), timeout=10.0)


def test_identify_applies_through_the_parameters(context: object, executor: object) -> None:
    obs = _observer(context, Ka=8000.0, Kb=2.0 / math.sqrt(8000.0), **WRONG)
    feed = _Motion(context)
    executor.add_node(obs)
    executor.add_node(feed.node)
    try:
        feed.run(executor, 0.5)
        early = _identify(executor, feed)
        print(early.message)
        assert not early.success and 'needs 2 s of free motion over 0.2 rad' in early.message
        feed.run(executor, 2.0)
        diag = feed.diagnostics(executor, 'held_flag_fit')
        print(diag['message'])
        assert diag['level'] == 1 and 'model error' in diag['message'] and \
            '~/identify' in diag['message']
        feed.run(executor, 3.0)
        res = _identify(executor, feed)
        print(res.message)
        assert res.success, res.message
        mass = obs.get_parameter('load_mass').value
        assert mass == pytest.approx(TRUE[0], rel=0.01)
        assert obs.get_parameter('friction_coulomb').value == pytest.approx(TRUE[1], rel=0.15)
        names = {p.name for e in feed.events if e.node == '/observer'
                 for p in e.changed_parameters}
        assert {'load_mass', 'friction_coulomb', 'friction_viscous'} <= names
        feed.run(executor, 1.0)
        # bumpless: the estimate decays through the observer, no step; then it is clean
        r = [m.effort[0] for m in feed.out[-500:]]
        assert max(abs(x) for x in r[-250:]) < 0.05
        assert max(abs(a - b) for a, b in zip(r, r[1:])) < 0.1
        diag = feed.diagnostics(executor, 'identify_residual_after')
        assert diag['identify_ok'] == 'True' and float(diag['identify_condition']) < 100
        assert not obs.core.last.contact.any()
    finally:
        executor.remove_node(obs)
        executor.remove_node(feed.node)
        obs.destroy_node()
        feed.node.destroy_node()


def test_continuous_mode_adapts_the_parameters(context: object, executor: object) -> None:
    from rclpy.parameter import Parameter
    obs = _observer(context, **WRONG)
    feed = _Motion(context)
    executor.add_node(obs)
    executor.add_node(feed.node)
    try:
        assert obs.set_parameters([Parameter('identify_continuous', value=True)])[0].successful
        feed.run(executor, 3.0)
        assert obs.get_parameter('load_mass').value == pytest.approx(TRUE[0], rel=0.01)
        assert obs.ident.continuous_applied >= 1
        assert not obs.core.last.contact.any()
        # a new friction shape: the stored rows no longer fit the regressor, they are dropped
        assert len(obs.ident.core.window()[0]) > 1000
        assert obs.set_parameters([Parameter('friction_v_eps', value=0.02)])[0].successful
        assert len(obs.ident.core.window()[0]) == 0
    finally:
        executor.remove_node(obs)
        executor.remove_node(feed.node)
        obs.destroy_node()
        feed.node.destroy_node()


def test_bias_and_resolution_refused_at_startup_and_runtime(context: object) -> None:
    from rclpy.parameter import Parameter
    from collab_joint_force.params import ConfigError
    with pytest.raises(ConfigError, match=r'bias_time_constant 0.01 s .*bias_contact_rate.*'
                                          r'bias_max_delay 0.015 s.*use >= 0.191 s'):
        _observer(context, bias_time_constant=0.01)
    with pytest.raises(ConfigError, match=r'collision_threshold 0.08 Nm is below 2 x the '
                                          r'torque resolution 0.9587 Nm.*use >= 1.917 Nm'):
        _observer(context, collision_threshold=0.08, torque_resolution=0.9587)
    obs = _observer(context, collision_threshold=0.08, torque_resolution=0.03)
    try:
        res = obs.set_parameters([Parameter('torque_resolution', value=0.9587)])[0]
        assert not res.successful and '0.08 Nm' in res.reason and '0.9587 Nm' in res.reason
        res = obs.set_parameters([Parameter('bias_time_constant', value=0.01)])[0]
        assert not res.successful and 'use >= 0.0329 s' in res.reason
        assert obs.set_parameters([Parameter('bias_time_constant', value=0.5)])[0].successful
        assert obs.set_parameters([Parameter('collision_threshold', value=0.06)])[0].successful
    finally:
        obs.destroy_node()


def test_bridge_states_its_torque_resolution(context: object, executor: object) -> None:
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.sim_bridge import SimBridge
    node = SimBridge(context=context, parameter_overrides=[
        Parameter('link_encoder_bits', value=16), Parameter('torque_resolution', value=0.0)])
    feed = _Motion(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    try:
        value = node.get_parameter('torque_resolution').value
        assert value == pytest.approx(1e4 * 2 * math.pi / 2 ** 16)
        assert node.describe_parameter('torque_resolution').read_only
        assert not node.set_parameters([Parameter('torque_resolution', value=0.1)])[0].successful
        diag = feed.diagnostics(executor, 'torque_resolution')
        assert diag['torque_resolution'] == '0.9587' and diag['effort_source'] == 'joint_torque'
    finally:
        executor.remove_node(node)
        executor.remove_node(feed.node)
        node.destroy_node()
        feed.node.destroy_node()


def test_noise_floor_measured_in_free_motion(context: object, executor: object) -> None:
    # friction model 0.035 Nm too high: a residual of +-0.035 Nm, never a contact at 0.05 Nm
    obs = _observer(context, collision_threshold=0.05, friction_coulomb=0.085)
    feed = _Motion(context)
    executor.add_node(obs)
    executor.add_node(feed.node)
    try:
        feed.run(executor, 2.0)
        diag = feed.diagnostics(executor, 'free_residual_peak')
        print(diag['message'])
        assert not obs.core.last.contact.any()
        assert float(diag['free_residual_peak']) == pytest.approx(0.035, abs=0.008)
        assert diag['level'] == 1 and 'noise floor' in diag['message'] and \
            '0.05 Nm' in diag['message']
    finally:
        executor.remove_node(obs)
        executor.remove_node(feed.node)
        obs.destroy_node()
        feed.node.destroy_node()
