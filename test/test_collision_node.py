"""The observer node's ``collision`` topic in-process: residual against ``expected_torque``."""

from __future__ import annotations

from conftest import spin_until


def _observer(context: object, **overrides: object):
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.observer import ObserverNode
    return ObserverNode(context=context,
                        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


class _Feed:
    """Joint states of a link held still under ``tau_ext``, and the controller's expectation
    of the previous sample (one cycle late, as the controller answers)."""

    def __init__(self, context: object) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from collab_joint_force import qos
        self.node = Node('collision_feed', context=context)
        self.js = self.node.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.ex = self.node.create_publisher(JointState, 'expected_torque', qos.CONTROL_PUB)
        self.out: list = []
        self.col: list = []
        self.node.create_subscription(JointState, 'external_torque', self.out.append,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'collision', self.col.append, qos.STATE)
        self.t = 100.0

    def send(self, tau_ext: float, expected: float | None) -> None:
        from sensor_msgs.msg import JointState
        from collab_joint_force.conversions import fill_joint_state
        from collab_joint_force.core.dynamics import SingleJoint
        if expected is not None:    # the answer to the last estimate, stamped like it
            self.ex.publish(fill_joint_state(JointState(), self.t, ['joint1'], [], [],
                                             [expected]))
        self.t += 0.002
        tau = float(SingleJoint().gravity(0.3)) - tau_ext
        self.js.publish(fill_joint_state(JointState(), self.t, ['joint1'], [0.3], [0.0], [tau]))


def _run(executor: object, feed: _Feed, tau_ext: float, expected: float | None,
         n: int) -> None:
    start = len(feed.out)
    sent = [0]

    def done() -> bool:
        if sent[0] < n and len(feed.out) >= start + sent[0]:
            feed.send(tau_ext, expected)
            sent[0] += 1
        return len(feed.out) >= start + n
    assert spin_until(executor, done, timeout=20.0), f'{len(feed.out) - start} of {n} outputs'


def _values(msg: object) -> dict:
    return dict(zip(msg.name, msg.position))


def _diag(executor: object, context: object) -> dict:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from collab_joint_force import qos
    sub = Node('diag_listen', context=context)
    got: list = []
    sub.create_subscription(DiagnosticArray, '/diagnostics', got.append, qos.DIAGNOSTICS)
    executor.add_node(sub)
    try:
        assert spin_until(executor, lambda: any(
            s.name.startswith('observer') for m in got for s in m.status), timeout=5.0)
        st = [s for m in got for s in m.status if s.name.startswith('observer')][-1]
        return {'level': int.from_bytes(st.level, 'little') if isinstance(st.level, bytes)
                else int(st.level), 'message': st.message,
                **{kv.key: kv.value for kv in st.values}}
    finally:
        executor.remove_node(sub)
        sub.destroy_node()


def test_intended_contact_is_no_collision_a_push_on_top_is(context: object,
                                                           executor: object) -> None:
    node = _observer(context, collision_threshold=0.3)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    try:
        assert spin_until(executor, lambda: feed.js.get_subscription_count() > 0
                          and feed.ex.get_subscription_count() > 0, timeout=5.0)
        _run(executor, feed, 0.0, 0.0, 50)
        assert not feed.col, 'no collision message before any state change'
        # pressing 2.9 Nm (the surface pushes back: -2.9 Nm), expected by the controller
        _run(executor, feed, -2.9, -2.9, 300)
        assert abs(feed.out[-1].effort[0] + 2.9) < 1e-2
        assert not any(_values(m)['joint1/active'] for m in feed.col), 'intended contact'
        # the surface softens: the estimate falls short of the expectation: no collision
        _run(executor, feed, -0.6, -2.9, 150)
        assert not any(_values(m)['joint1/active'] for m in feed.col), 'softening'
        # a push of 1 Nm on top of the tracked 2.9 Nm
        _run(executor, feed, -3.9, -2.9, 150)
        assert spin_until(executor, lambda: any(_values(m)['joint1/active'] for m in feed.col),
                          timeout=2.0)
        first = next(m for m in feed.col if _values(m)['joint1/active'])
        v = _values(first)
        assert list(first.name) == ['joint1/active', 'joint1/residual', 'joint1/threshold',
                                    'joint1/expected']
        assert v['joint1/threshold'] == 0.3
        # the controller's -2.9 plus the drift followed while the estimate rose past it,
        # before the collision was pending (at most collision_drift_rate)
        assert -3.0 < v['joint1/expected'] <= -2.9
        assert -1.0 < v['joint1/residual'] < -0.3, v     # estimate - expected, just over
        stamp = first.header.stamp.sec + first.header.stamp.nanosec * 1e-9
        assert 100.0 < stamp <= feed.t + 1e-6
        d = _diag(executor, context)
        assert d['collision'] == '[True]' and 'collision on' in d['message'], d
        assert d['collision_rule'].startswith('residual'), d
    finally:
        executor.remove_node(feed.node)
        executor.remove_node(node)
        feed.node.destroy_node()
        node.destroy_node()


def test_stale_expectation_falls_back_to_the_estimate(context: object,
                                                      executor: object) -> None:
    node = _observer(context, collision_threshold=0.3, expected_timeout=0.01)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    try:
        assert spin_until(executor, lambda: feed.js.get_subscription_count() > 0
                          and feed.ex.get_subscription_count() > 0, timeout=5.0)
        _run(executor, feed, -2.9, -2.9, 300)
        assert not any(_values(m)['joint1/active'] for m in feed.col)
        # the controller is gone: after expected_timeout the rule is |estimate| > threshold
        _run(executor, feed, -2.9, None, 30)
        assert spin_until(executor, lambda: any(_values(m)['joint1/active'] for m in feed.col),
                          timeout=2.0)
        v = _values(next(m for m in feed.col if _values(m)['joint1/active']))
        assert v['joint1/expected'] == 0.0 and v['joint1/residual'] < -2.8, v
        d = _diag(executor, context)
        assert 'expected_torque stale' in d['message'], d
        assert d['collision_rule'].startswith('no fresh expected_torque'), d
    finally:
        executor.remove_node(feed.node)
        executor.remove_node(node)
        feed.node.destroy_node()
        node.destroy_node()
