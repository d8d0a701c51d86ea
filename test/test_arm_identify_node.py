"""``~/identify`` on the arm through the nodes (issue 26, item 1): ``sim_bridge`` with
``robot: panda`` carrying an unannounced 1 kg payload 5 cm beyond the flange (lockstep), the
``observer`` with ``model: urdf``, a probe moving every joint slowly through several postures;
after 4.5 s of simulated time the probe calls ``~/identify``. The observer sets
``ee_payload_mass`` and ``ee_payload_com`` through its parameters, and its estimate of the
external torque (none is applied) falls from the payload's weight to the noise."""

from __future__ import annotations

from typing import Any, List

import numpy as np
import pytest

from conftest import spin_until

AMP = np.array([0.4, 0.3, 0.4, 0.3, 0.8, 0.5, 0.8])      # rad: scenarios.arm's payload motion
W = np.array([0.5, 0.7, 0.6, 0.8, 0.9, 1.1, 1.3])        # rad/s


class _Probe:
    def __init__(self, context: object) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        from collab_joint_force import qos
        from collab_joint_force.arm.panda import READY
        self.node = Node('arm_identify_probe', context=context)
        self.q0 = np.array(READY)
        self.t = 0.0
        self.err: List[tuple] = []       # (t, worst joint |estimate - truth| [Nm])
        self._truth: Any = None
        self.cmd = self.node.create_publisher(Float64MultiArray, 'position_command',
                                              qos.CONTROL_PUB)
        self.node.create_subscription(JointState, 'joint_states', self._on_state,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self._on_truth,
                                      qos.STATE)
        self.node.create_subscription(JointState, 'external_torque', self._on_estimate,
                                      qos.CONTROL_SUB)
        self.identify = self.node.create_client(Trigger, 'observer/identify')

    def _on_state(self, msg: Any) -> None:
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force.conversions import stamp_to_sec
        self.t = stamp_to_sec(msg.header.stamp)
        q = self.q0 + AMP * np.sin(W * self.t)
        self.cmd.publish(Float64MultiArray(data=q.tolist()))

    def _on_truth(self, msg: Any) -> None:
        self._truth = msg

    def _on_estimate(self, msg: Any) -> None:
        from collab_joint_force.arm.panda import JOINT_NAMES
        if self._truth is None:
            return
        names = list(self._truth.name)
        tau = np.array([self._truth.position[names.index(f'{j}/tau_ext')] for j in JOINT_NAMES])
        self.err.append((self.t, float(np.abs(np.array(msg.effort) - tau).max())))


@pytest.mark.slow
def test_identify_on_the_arm_finds_the_payload_and_clears_the_estimate(
        context: object, executor: object) -> None:
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.sim_bridge import SimBridge
    bridge = SimBridge(context=context, parameter_overrides=[
        Parameter('robot', value='panda'), Parameter('mode', value='lockstep'),
        Parameter('lockstep_timeout', value=0.01), Parameter('surface_stiffness', value=0.0),
        Parameter('arm_payload', value=1.0)])
    observer = ObserverNode(context=context, parameter_overrides=[
        Parameter('model', value='urdf'), Parameter('robot_description', value=panda_urdf()),
        Parameter('joint_names', value=list(JOINT_NAMES))])
    probe = _Probe(context)
    for node in (bridge, observer, probe.node):
        executor.add_node(node)
    assert spin_until(executor, lambda: probe.t > 4.5, timeout=240.0), f'at {probe.t:.2f} s'
    future = probe.identify.call_async(Trigger.Request())
    assert spin_until(executor, future.done, timeout=60.0)
    reply = future.result()
    print(f'arm ~/identify: {reply.message} (collision_threshold '
          f"{observer.get_parameter('collision_threshold').value} Nm)")
    assert reply.success, reply.message
    mass = observer.get_parameter('ee_payload_mass').value
    com = observer.get_parameter('ee_payload_com').value
    assert abs(mass - 1.0) < 0.05, reply.message
    assert abs(com[2] - 0.157) < 0.02 and abs(com[0]) < 0.02 and abs(com[1]) < 0.02, com
    t_id = probe.t
    assert spin_until(executor, lambda: probe.t > t_id + 1.0, timeout=120.0)
    before = [e for t, e in probe.err if 1.0 < t < 4.5]
    after = [e for t, e in probe.err if t > t_id + 0.3]
    print(f'arm ~/identify: worst joint error mean {np.mean(before):.3f} Nm before, '
          f'{np.mean(after):.3f} Nm after')
    assert np.mean(before) > 1.0           # the payload's weight was there to find
    assert np.mean(after) < 0.15


def test_identify_on_the_arm_refuses_a_window_without_motion(context: object,
                                                             executor: object) -> None:
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf
    from collab_joint_force.nodes.observer import ObserverNode
    observer = ObserverNode(context=context, parameter_overrides=[
        Parameter('model', value='urdf'), Parameter('robot_description', value=panda_urdf()),
        Parameter('joint_names', value=list(JOINT_NAMES))])
    executor.add_node(observer)
    reply = observer.ident.on_identify(Trigger.Request(), Trigger.Response())
    assert not reply.success and 'identify_min_time' in reply.message, reply.message
