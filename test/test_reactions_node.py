"""The impedance_controller node's collision reactions in-process: the ``collision`` topic,
the reaction parameters, ``~/reset``, ``~/status`` and ``/diagnostics`` fields."""

from __future__ import annotations

from typing import Iterator

import pytest

from conftest import spin_future, spin_until

from collab_joint_force.core.law.reactions import STATES, TAKEN


class _Rig:
    """Joint states and estimates of a still link, the observer's ``collision``; records the
    controller's commands and status."""

    def __init__(self, context: object) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from collab_joint_force import qos
        self.node = Node('reaction_rig', context=context)
        self.js = self.node.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.et = self.node.create_publisher(JointState, 'external_torque', qos.CONTROL_PUB)
        self.col = self.node.create_publisher(JointState, 'collision', qos.STATE)
        self.cmds: list = []
        self.status: list = []
        self.node.create_subscription(Float64MultiArray, 'position_command',
                                      lambda m: self.cmds.append(m.data[0]), qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'impedance_controller/status',
                                      self.status.append, qos.STATE)
        self.reset = self.node.create_client(Trigger, 'impedance_controller/reset')
        self.t = 20.0
        self.q = 0.2

    def collision(self, active: bool, residual: float = 0.5) -> None:
        from sensor_msgs.msg import JointState
        from collab_joint_force.conversions import sec_to_stamp
        msg = JointState()
        sec_to_stamp(self.t, msg.header.stamp)
        msg.name = ['joint1/active', 'joint1/residual', 'joint1/threshold', 'joint1/expected']
        msg.position = [1.0 if active else 0.0, residual, 0.3, 0.0]
        self.col.publish(msg)

    def run(self, executor: object, n: int) -> None:
        from sensor_msgs.msg import JointState
        from collab_joint_force.conversions import fill_joint_state
        start, sent = len(self.cmds), [0]

        def done() -> bool:
            if sent[0] < n and len(self.cmds) >= start + sent[0]:
                self.t += 0.002
                self.js.publish(fill_joint_state(JointState(), self.t, ['joint1'], [self.q],
                                                 [0.0], [0.0]))
                self.et.publish(fill_joint_state(JointState(), self.t, ['joint1'], [], [],
                                                 [0.0]))
                sent[0] += 1
            return len(self.cmds) >= start + n
        assert spin_until(executor, done, timeout=20.0), f'{len(self.cmds) - start} of {n}'

    def last(self) -> dict:
        m = self.status[-1]
        return dict(zip(m.name, m.position))


@pytest.fixture
def rig(context: object, executor: object) -> Iterator[tuple]:
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    ctl = ImpedanceControllerNode(context=context, parameter_overrides=[
        Parameter('collision_reaction', value='hold')])
    r = _Rig(context)
    executor.add_node(ctl)
    executor.add_node(r.node)
    try:
        assert spin_until(executor, lambda: r.js.get_subscription_count() > 0 and
                          r.col.get_subscription_count() > 0 and
                          r.reset.service_is_ready() and
                          r.node.count_publishers('impedance_controller/status') > 0,
                          timeout=10.0)
        yield ctl, r
    finally:
        executor.remove_node(ctl)
        executor.remove_node(r.node)
        ctl.destroy_node()
        r.node.destroy_node()


def _set(ctl: object, **kw: object) -> list:
    from rclpy.parameter import Parameter
    return ctl.set_parameters([Parameter(k, value=v) for k, v in kw.items()])


def test_collision_holds_until_reset(rig: tuple, executor: object) -> None:
    ctl, r = rig
    r.run(executor, 10)
    assert r.last()['joint1/collision'] == STATES.index('normal')
    r.collision(True)
    r.q = 0.21                       # the link moves: a held command does not follow
    r.run(executor, 10)
    st = r.last()
    assert st['joint1/collision'] == STATES.index('collided')
    assert st['joint1/reaction'] == TAKEN.index('hold')
    held = r.cmds[-1]
    r.collision(False)
    r.run(executor, 10)
    assert r.cmds[-10:] == [held] * 10 and r.last()['joint1/collision'] == 2
    res = spin_future(executor, r.reset.call_async(_trigger()), timeout=5.0)
    assert res.success and 'collided' in res.message
    r.run(executor, 5)
    assert r.last()['joint1/collision'] == STATES.index('normal')
    assert abs(r.cmds[-5] - held) < 1e-3        # free motion from where it was: no jump


def _trigger() -> object:
    from std_srvs.srv import Trigger
    return Trigger.Request()


def test_reaction_parameters_at_run_time(rig: tuple, executor: object) -> None:
    ctl, r = rig
    assert all(x.successful for x in _set(ctl, collision_reaction='retract',
                                          retract_distance=0.01, retract_speed=0.05))
    assert ctl.cyc.reactions.cfg.reaction == 'retract'
    assert ctl.cyc.reactions.cfg.retract_distance == 0.01
    bad = _set(ctl, collision_reaction='explode')
    assert not bad[0].successful and 'collision_reaction' in bad[0].reason
    bad = _set(ctl, retract_speed=0.9)              # above contact_speed_max = 0.4
    assert not bad[0].successful and 'contact_speed_max' in bad[0].reason
    assert ctl.cyc.reactions.cfg.retract_speed == 0.05
    ro = _set(ctl, force_max=50.0)                  # the hard limits are read-only
    assert not ro[0].successful
    assert ctl.cyc.reactions.cfg.force_max == 25.0
    r.run(executor, 5)
    r.collision(True)
    r.run(executor, 150)                           # 0.01 rad at 0.05 rad/s: 0.2 s
    assert r.last()['joint1/reaction'] == TAKEN.index('retract')
    assert r.cmds[-1] == pytest.approx(0.2 - 0.01, abs=1e-9)


def test_startup_refuses_a_force_limit_below_fd_max(context: object) -> None:
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    from collab_joint_force.params import ConfigError
    with pytest.raises(ConfigError, match='force_max'):
        ImpedanceControllerNode(context=context, parameter_overrides=[
            Parameter('force_max', value=10.0)])


def test_bad_collision_message_is_rejected_not_applied(rig: tuple, executor: object) -> None:
    from sensor_msgs.msg import JointState
    ctl, r = rig
    r.run(executor, 5)
    msg = JointState()
    msg.name = ['joint1/active']
    msg.position = [1.0]                             # no residual
    r.col.publish(msg)
    assert spin_until(executor, lambda: 'collision' in ctl._last_reason, timeout=5.0)
    r.run(executor, 5)
    assert r.last()['joint1/collision'] == STATES.index('normal')


def test_diagnostics_tell_the_collision_state(rig: tuple, executor: object,
                                              context: object) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from collab_joint_force import qos
    ctl, r = rig
    r.run(executor, 5)
    r.collision(True)
    r.run(executor, 5)
    sub = Node('diag_listen', context=context)
    got: list = []
    sub.create_subscription(DiagnosticArray, '/diagnostics', got.append, qos.DIAGNOSTICS)
    executor.add_node(sub)
    try:
        def mine() -> list:
            return [s for m in got for s in m.status if 'impedance controller' in s.name]
        assert spin_until(executor, lambda: bool(mine()), timeout=5.0)
        st = mine()[-1]
        values = {kv.key: kv.value for kv in st.values}
        assert values['collision_state'] == 'collided'
        assert values['reaction_taken'] == 'hold'
        assert 'collided' in st.message and '~/reset' in st.message
    finally:
        executor.remove_node(sub)
        sub.destroy_node()
