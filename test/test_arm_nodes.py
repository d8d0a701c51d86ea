"""The 7-joint arm through the nodes (issue 26): ``sim_bridge`` with ``robot: panda`` and the
``observer`` with ``model: urdf`` in one executor, a probe commanding the flange into the
plane under it: every topic carries one entry per joint, and the observer's estimate is the
contact's joint torques the bridge's ground truth reports."""

from __future__ import annotations

from typing import Any, List

import numpy as np

from conftest import spin_until


def _nodes(context: object) -> tuple:
    from rclpy.parameter import Parameter
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.sim_bridge import SimBridge
    bridge = SimBridge(context=context, parameter_overrides=[
        Parameter('robot', value='panda'), Parameter('mode', value='lockstep'),
        Parameter('lockstep_timeout', value=0.01), Parameter('surface_stiffness', value=1e4)])
    observer = ObserverNode(context=context, parameter_overrides=[
        Parameter('model', value='urdf'), Parameter('robot_description', value=panda_urdf()),
        Parameter('joint_names', value=list(JOINT_NAMES))])
    return bridge, observer


class _Probe:
    """Records joint states, estimates and ground truth; commands the flange down 4 mm (2 mm
    into the plane) over 0.5 s of simulated time, one command per joint state."""

    def __init__(self, context: object) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        from collab_joint_force.arm.panda import panda_urdf, READY
        from collab_joint_force.arm.urdf import UrdfModel
        self.node = Node('arm_probe', context=context)
        self.states: List[Any] = []
        self.estimates: List[Any] = []
        self.truth: List[Any] = []
        q0 = np.array(READY)
        jv = UrdfModel(panda_urdf()).ee_jacobian(q0)[:3]
        self.q0, self.dq = q0, np.linalg.pinv(jv) @ np.array([0.0, 0.0, -0.004])
        self.cmd = self.node.create_publisher(Float64MultiArray, 'position_command',
                                              qos.CONTROL_PUB)
        self.node.create_subscription(JointState, 'joint_states', self._on_state,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'external_torque', self.estimates.append,
                                      qos.STATE)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self.truth.append,
                                      qos.STATE)
        self.collisions: List[Any] = []
        self.node.create_subscription(JointState, 'collision', self.collisions.append,
                                      qos.STATE)

    def _on_state(self, msg: Any) -> None:
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force.conversions import stamp_to_sec
        self.states.append(msg)
        t = stamp_to_sec(msg.header.stamp)
        q = self.q0 + self.dq * min(1.0, t / 0.5)
        self.cmd.publish(Float64MultiArray(data=q.tolist()))


def test_panda_bridge_and_urdf_observer(context: object, executor: object) -> None:
    from collab_joint_force.arm.panda import JOINT_NAMES
    from collab_joint_force.conversions import stamp_to_sec
    from collab_joint_force.schemas.sim_bridge import ARM_TRUTH_JOINT
    bridge, observer = _nodes(context)
    probe = _Probe(context)
    for node in (bridge, observer, probe.node):
        executor.add_node(node)

    def pressed() -> bool:
        return bool(probe.states) and stamp_to_sec(probe.states[-1].header.stamp) > 1.0 \
            and len(probe.estimates) > 10 and len(probe.truth) > 10
    assert spin_until(executor, pressed, timeout=120.0)
    js = probe.states[-1]
    assert list(js.name) == list(JOINT_NAMES) and len(js.position) == len(js.effort) == 7
    est = probe.estimates[-1]
    assert list(est.name) == list(JOINT_NAMES)
    truth = probe.truth[-1]
    names = list(truth.name)
    tau_ext = np.array([truth.position[names.index(f'{j}/tau_ext')] for j in JOINT_NAMES])
    force = truth.position[names.index('contact_force')]
    assert len(names) == 7 * len(ARM_TRUTH_JOINT) + 7
    assert 15.0 < force < 25.0, f'contact force {force} N for 2 mm into 10000 N/m'
    err = np.abs(np.array(est.effort) - tau_ext).max()
    assert err < 0.3, f'observer vs truth: worst joint {err:.3f} Nm ({est.effort} vs {tau_ext})'
    # no controller sends an expectation: the press is a collision to the observer, and it
    # names the link; a force down the flange's axis turns no joint 7 (the rule's blind spot,
    # core.observer.localize), so link 6 or 7
    assert probe.collisions, 'no collision message'
    col = probe.collisions[-1]
    assert list(col.name)[-1] == 'collision/link' and len(col.name) == 7 * 4 + 1
    assert col.position[-1] in (6.0, 7.0), f'link named {col.position[-1]}'


def test_panda_bridge_configuration_refused_with_reasons() -> None:
    from collab_joint_force.params import defaults
    from collab_joint_force.schemas import sim_bridge as sb
    cfg = defaults(sb.SCHEMA)
    cfg['robot'] = 'panda'
    assert sb.validate(cfg) == []
    cfg['arm_q0'] = [0.0] * 7           # joint 4 cannot be straight
    assert any('panda_joint4 = 0 rad is outside its limits' in r for r in sb.validate(cfg))
    cfg['arm_q0'] = [0.0, 0.0]
    assert any('arm_q0 needs 7 angles' in r for r in sb.validate(cfg))
    cfg['joint_names'] = ['a']
    assert any('publishes its own joints' in r for r in sb.validate(cfg))
