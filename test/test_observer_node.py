"""The observer node in-process: estimates, name matching, bad input, runtime gains."""

from __future__ import annotations

import math

from conftest import spin_future, spin_until


def _observer(context: object, **overrides: object):
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.observer import ObserverNode
    return ObserverNode(context=context,
                        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


class _Feed:
    """Publishes synthetic joint states of a link held still under gravity plus tau_ext."""

    def __init__(self, context: object) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool
        from collab_joint_force import qos
        self.node = Node('observer_feed', context=context)
        self.pub = self.node.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.out: list = []
        self.contact: list = []
        self.node.create_subscription(JointState, 'external_torque', self.out.append,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(Bool, 'contact', lambda m: self.contact.append(m.data),
                                      qos.STATE)
        self.t = 100.0
        self.names = ['joint1']

    def send(self, tau_ext: float, q: float = 0.3, **override: object) -> None:
        from sensor_msgs.msg import JointState
        from collab_joint_force.conversions import fill_joint_state
        from collab_joint_force.core.dynamics import SingleJoint
        self.t += 0.002
        # link at rest: tau_j + tau_ext = G(q)
        tau = float(SingleJoint().gravity(q)) - tau_ext
        msg = fill_joint_state(JointState(), self.t, self.names, [q], [0.0], [tau])
        for k, v in override.items():
            setattr(msg, k, v)
        self.pub.publish(msg)


def _run(executor: object, feed: _Feed, tau_ext: float, n: int) -> None:
    start = len(feed.out)
    sent = [0]

    def done() -> bool:
        if sent[0] < n and len(feed.out) >= start + sent[0]:
            feed.send(tau_ext)
            sent[0] += 1
        return len(feed.out) >= start + n
    assert spin_until(executor, done, timeout=20.0), f'{len(feed.out) - start} of {n} outputs'


def test_estimates_step_and_flags_contact(context: object, executor: object) -> None:
    node = _observer(context)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    assert spin_until(executor, lambda: feed.pub.get_subscription_count() > 0, timeout=5.0)
    _run(executor, feed, 0.0, 50)
    assert abs(feed.out[-1].effort[0]) < 1e-6
    _run(executor, feed, 3.0, 300)
    est = feed.out[-1]
    assert est.name == ['joint1']
    assert abs(est.effort[0] - 3.0) < 1e-3, est.effort
    assert spin_until(executor, lambda: bool(feed.contact) and feed.contact[-1], timeout=2.0)


def test_bad_input_never_reaches_the_estimate(context: object, executor: object) -> None:
    node = _observer(context)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    assert spin_until(executor, lambda: feed.pub.get_subscription_count() > 0, timeout=5.0)
    _run(executor, feed, 1.0, 200)
    before = len(feed.out)
    for bad in ({'position': [math.nan]}, {'effort': [math.inf]}, {'name': ['other']},
                {'name': ['joint1', 'joint1'], 'position': [0.3, 0.3]},
                {'velocity': [0.0, 1.0]}, {'position': [1e9]}):
        feed.send(1.0, **bad)
        executor.spin_once(timeout_sec=0.05)
    spin_until(executor, lambda: False, timeout=0.3)
    assert len(feed.out) == before, 'a rejected message produced an estimate'
    _run(executor, feed, 1.0, 20)
    assert all(math.isfinite(m.effort[0]) for m in feed.out)
    assert abs(feed.out[-1].effort[0] - 1.0) < 0.02


def _rdot(node: object, Ka: float, Kb: float) -> tuple:
    """The node's estimate and its rate [Nm/s] from the core's state, ``Ka (e - Kb r)``."""
    st = node.core.state()
    return float(st.r_raw[0]), Ka * (float(st.e[0]) - Kb * float(st.r_raw[0]))


def test_runtime_gains_bumpless_and_validated(context: object, executor: object) -> None:
    """Gains set 20 ms into a torque step (r' ~30 Nm/s): the estimates after the change are
    the new observer's exact response from (r, r') at the change, as is the whole
    reconfiguration 20 ms into the next step. Resetting r' would miss by 0.1 Nm and more."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from test_observer_core import continuation
    node = _observer(context)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    client_node = Node('observer_param_client', context=context)
    executor.add_node(client_node)
    client = AsyncParameterClient(client_node, 'observer')
    assert spin_until(executor, client.services_are_ready, timeout=10.0)
    assert spin_until(executor, lambda: feed.pub.get_subscription_count() > 0, timeout=5.0)
    _run(executor, feed, 2.0, 300)
    _run(executor, feed, 4.0, 10)     # a 2 Nm step, 20 ms ago
    r0, rdot = _rdot(node, 2000.0, 0.045)
    assert rdot > 20.0 and abs(feed.out[-1].effort[0] - r0) < 1e-12, (r0, rdot)
    res = spin_future(executor, client.set_parameters([Parameter('Ka', value=8000.0),
                                                       Parameter('Kb', value=0.0225)]))
    assert all(r.successful for r in res.results), res
    _run(executor, feed, 4.0, 10)
    got = [m.effort[0] for m in feed.out[-10:]]
    # the link is at rest: d is the 4 Nm exactly, and so is the continuation
    want = continuation(r0, rdot, 4.0, 8000.0, 0.0225, 10)
    assert max(abs(g - w) for g, w in zip(got, want)) < 1e-6, (got, list(want))
    # outside the accuracy region wn * dt <= 1 at the 2 ms nominal period: Ka > 250000
    res = spin_future(executor, client.set_parameters([Parameter('Ka', value=1e6)]))
    assert not res.results[0].successful and '250000' in res.results[0].reason, res
    assert node.params['Ka'] == 8000.0
    res = spin_future(executor, client.set_parameters([Parameter('Ka', value=math.nan)]))
    assert not res.results[0].successful
    # non-gain parameters: whole reconfiguration, still bumpless, contact flag kept
    _run(executor, feed, 4.0, 200)
    _run(executor, feed, 2.0, 10)     # a step down, 20 ms ago
    r0, rdot = _rdot(node, 8000.0, 0.0225)
    assert rdot < -20.0, (r0, rdot)
    res = spin_future(executor, client.set_parameters_atomically(
        [Parameter('collision_threshold', value=0.5), Parameter('max_gap', value=0.1)]))
    assert res.result.successful, res.result.reason
    _run(executor, feed, 2.0, 10)
    got = [m.effort[0] for m in feed.out[-10:]]
    want = continuation(r0, rdot, 2.0, 8000.0, 0.0225, 10)
    assert max(abs(g - w) for g, w in zip(got, want)) < 1e-6, (got, list(want))
    assert node.core.detector.contact.all() and node.core.detector.params.threshold == 0.5


def test_refuses_to_start_with_unstable_gains(context: object) -> None:
    import pytest
    from collab_joint_force.params import ConfigError
    with pytest.raises(ConfigError, match='250000'):
        _observer(context, Ka=1e6)
    with pytest.raises(ConfigError, match='zeta|Kb'):
        _observer(context, Ka=2000.0, Kb=0.001)


def test_stamps_zero_repeated_backwards_and_jumps(context: object, executor: object) -> None:
    node = _observer(context)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    assert spin_until(executor, lambda: feed.pub.get_subscription_count() > 0, timeout=5.0)
    _run(executor, feed, 1.0, 200)
    settled = feed.out[-1].effort[0]

    def send_at(t: float) -> int:
        n = len(feed.out)
        feed.t = t - 0.002
        feed.send(1.0)
        spin_until(executor, lambda: len(feed.out) > n, timeout=0.3)
        return len(feed.out) - n
    t_last = feed.t
    assert send_at(0.0) == 0, 'a zero stamp produced an estimate'
    assert send_at(t_last) == 0, 'a repeated stamp produced an estimate'
    assert send_at(t_last - 0.01) == 0, 'a stamp going back produced an estimate'
    assert node.core.last.status == 'held'
    # a jump of seconds resets (with a warning) and the estimate carries on, finite
    assert send_at(t_last + 3.0) == 1
    assert node._resets == 1 and math.isfinite(feed.out[-1].effort[0])
    _run(executor, feed, 1.0, 50)
    assert abs(feed.out[-1].effort[0] - settled) < 0.02


def test_start_up_builds_one_model_and_one_cycle(context: object, monkeypatch: object) -> None:
    """The parameter path goes straight down: the node builds its cycle once from the
    validated values (one model, shared by the observer and the identification)."""
    from collab_joint_force.nodes import observer as node_mod
    from collab_joint_force.schemas import observer as schema
    calls: list = []
    real = schema.build_model
    monkeypatch.setattr(schema, 'build_model', lambda cfg: calls.append(cfg) or real(cfg))
    monkeypatch.setattr(node_mod, 'build_model', schema.build_model)
    node = _observer(context, load_mass=0.4)
    try:
        assert len(calls) == 1
        assert node.core is node.cyc.observer and node.ident.core is node.cyc.identifier
        assert node.collision.core is node.cyc.collision
        assert node.core.model.mass == 0.4
        node.set_parameters([_param('load_mass', 0.5)])       # a change builds one more
        assert len(calls) == 2
    finally:
        node.destroy_node()


def _param(name: str, value: object) -> object:
    from rclpy.parameter import Parameter
    return Parameter(name, value=value)
