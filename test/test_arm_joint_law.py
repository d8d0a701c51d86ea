"""The per-joint law on one joint of the arm (issue 26, item 3: "the per-joint law of today
for a single joint of the arm"), through the nodes: ``sim_bridge`` with ``robot: panda`` and
``command_joints: [panda_joint4]`` (lockstep; the other six joints keep the ready posture),
the ``observer`` on the URDF (7 joints) and the single-joint ``impedance_controller`` with
``joint_names: [panda_joint4]``, in one executor. At the ready posture joint 4 lowers the
flange by 0.472 m a radian (the flange Jacobian's z row), so the plane 2 mm under it is a
torsional surface of k 0.472^2 at joint 4: ``link_length`` 0.472 and ``surface_side`` -1
(joint 4 turns negative to press), ``M`` and ``B`` scaled by the lever squared. The
controller holds Fd at joint 4 on the plane's force through the observer's estimate (which
the bridge's ground truth checks) with the default reaction on: the observer takes the
controller's expectation for joint 4 and none for the others (``expected_array``), so the
contact's torque on joints 2 and 6 (J^T F) is flagged there, and the controller of joint 4
acts on its own joint's flag only."""

from __future__ import annotations

from typing import Any, List

import numpy as np
import pytest

from conftest import spin_until

LEVER = 0.472    # m of flange travel along -z per radian of joint 4 at the ready posture
FD = 4.72        # Nm at joint 4: 10 N on the plane
JOINT = 'panda_joint4'
#: the law's virtual mass and damping scaled from the paper's 0.25 m link to this lever
#: (x (0.472 / 0.25)^2 = 3.56): the same dynamics at the flange, the crossover check passed
M, B = 1.2 * (LEVER / 0.25) ** 2, 45.0 * (LEVER / 0.25) ** 2


def _nodes(context: object) -> tuple:
    from rclpy.parameter import Parameter
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.sim_bridge import SimBridge
    bridge = SimBridge(context=context, parameter_overrides=[
        Parameter('robot', value='panda'), Parameter('mode', value='lockstep'),
        Parameter('lockstep_timeout', value=0.01), Parameter('surface_stiffness', value=1e4),
        Parameter('command_joints', value=[JOINT])])
    observer = ObserverNode(context=context, parameter_overrides=[
        Parameter('model', value='urdf'), Parameter('robot_description', value=panda_urdf()),
        Parameter('joint_names', value=list(JOINT_NAMES))])
    ctrl = ImpedanceControllerNode(context=context, parameter_overrides=[
        Parameter('joint_names', value=[JOINT]), Parameter('link_length', value=LEVER),
        Parameter('surface_side', value=-1), Parameter('M', value=M),
        Parameter('B', value=B)])
    return bridge, observer, ctrl


class _Probe:
    """Publishes Fd and a reference 20 mrad past the plane on every joint state; records the
    bridge's ground truth and every command."""

    def __init__(self, context: object, q0: float) -> None:
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        self.node = Node('arm_joint_probe', context=context)
        self.t = 0.0
        self.q0 = q0
        self.truth: List[Any] = []
        self.commands: List[List[float]] = []
        self.fd = self.node.create_publisher(Float64MultiArray, 'desired_force',
                                             qos.CONTROL_PUB)
        self.ref = self.node.create_publisher(Float64MultiArray, 'reference_position',
                                              qos.CONTROL_PUB)
        self.node.create_subscription(JointState, 'joint_states', self._on_state,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self.truth.append,
                                      qos.STATE)
        self.col: List[Any] = []
        self.node.create_subscription(JointState, 'collision', self.col.append, qos.STATE)
        self.node.create_subscription(Float64MultiArray, 'position_command',
                                      lambda m: self.commands.append(list(m.data)),
                                      qos.CONTROL_SUB)

    def _on_state(self, msg: Any) -> None:
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force.conversions import stamp_to_sec
        self.t = stamp_to_sec(msg.header.stamp)
        self.fd.publish(Float64MultiArray(data=[FD]))
        self.ref.publish(Float64MultiArray(data=[self.q0 - 0.02]))

    def truth_of(self, field: str) -> float:
        names = list(self.truth[-1].name)
        return float(self.truth[-1].position[names.index(field)])


# -m slow (24 s on a loaded machine; make test is over its 10-minute budget); CI runs it
@pytest.mark.slow
def test_the_single_joint_law_presses_with_joint_4_of_the_arm(
        context: object, executor: object) -> None:
    from collab_joint_force.arm.panda import READY
    nodes = _nodes(context)
    probe = _Probe(context, READY[3])
    for node in (*nodes, probe.node):
        executor.add_node(node)
    forces: List[float] = []
    joints: List[List[float]] = []

    def settled() -> bool:
        if probe.truth:
            forces.append(probe.truth_of('contact_force'))
            joints.append([probe.truth_of(f'panda_joint{i}/q') for i in range(1, 8)])
        return probe.t > 4.0
    assert spin_until(executor, settled, timeout=300.0), f'simulated time {probe.t:.2f} s'
    late = np.array(forces[-250:])
    assert abs(late.mean() - FD / LEVER) < 0.5, \
        f'true normal force {late.mean():.2f} N, Fd {FD / LEVER:.2f} N'
    assert late.max() < FD / LEVER + 2.0, f'peak {late.max():.2f} N'
    # one entry a command; the other joints stayed at the ready posture (the servo's sag
    # under the press aside)
    assert probe.commands and {len(c) for c in probe.commands} == {1}
    q = np.array(joints[-1])
    others = [i for i in range(7) if i != 3]
    assert np.max(np.abs(q[others] - np.array(READY)[others])) < 5e-3, q - np.array(READY)
    assert q[3] < READY[3], 'joint 4 turned negative to press'
    # no collision on joint 4: the controller's expectation reached the observer
    assert probe.col and not any(m.position[list(m.name).index('panda_joint4/active')]
                                 for m in probe.col), 'joint 4 flagged a collision'


def test_an_expectation_of_some_joints_is_nothing_for_the_others() -> None:
    from sensor_msgs.msg import JointState
    from collab_joint_force.conversions import expected_array, JointMatcher, MessageError
    m = JointMatcher(['a', 'b', 'c'])
    assert expected_array(JointState(name=['b'], effort=[1.5]), m).tolist() == [0.0, 1.5, 0.0]
    assert expected_array(JointState(name=['c', 'a', 'b'], effort=[3.0, 1.0, 2.0]),
                          m).tolist() == [1.0, 2.0, 3.0]
    for bad in (JointState(name=['z'], effort=[1.0]), JointState(name=['a'], effort=[]),
                JointState(name=['a'], effort=[float('nan')])):
        try:
            expected_array(bad, m)
        except MessageError:
            continue
        raise AssertionError(f'accepted {bad}')


def test_command_joints_are_checked_against_the_bridges_joints() -> None:
    from collab_joint_force.params import defaults
    from collab_joint_force.schemas import sim_bridge as sb
    cfg = dict(defaults(sb.SCHEMA), robot='panda')
    assert sb.command_index(cfg) == list(range(7))
    assert sb.command_index(dict(cfg, command_joints=[JOINT, 'panda_joint2'])) == [3, 1]
    assert sb.validate(dict(cfg, command_joints=[JOINT])) == []
    assert any('not joints the bridge publishes' in r
               for r in sb.validate(dict(cfg, command_joints=['joint9'])))
    assert any('twice' in r for r in sb.validate(dict(cfg, command_joints=[JOINT, JOINT])))
