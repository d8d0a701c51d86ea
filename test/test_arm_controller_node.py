"""The end-effector force law through the nodes (issue 26, item 3): ``sim_bridge`` with
``robot: panda`` (lockstep), the ``observer`` with ``model: urdf`` and the ``arm_controller``
in one executor; a probe publishes the desired normal force and the flange's reference ramp
into the plane 2 mm under it. The controller holds the force the bridge's ground truth
measures, and publishes the wrench estimate, the per-joint expectation and its status."""

from __future__ import annotations

from typing import Any, List

import numpy as np
import pytest

from conftest import spin_until

FD = 10.0        # N
SPEED = 0.0025   # m/s of the reference (the arm press's 1x approach)
REACH = 0.0045   # m: 2.5 mm beyond the plane


def _nodes(context: object, **controller: Any) -> tuple:
    from rclpy.parameter import Parameter
    from collab_joint_force.nodes.arm_controller import ArmControllerNode
    from test_arm_nodes import _nodes as bridge_and_observer
    ctrl = ArmControllerNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in controller.items()])
    return (*bridge_and_observer(context), ctrl)


class _Probe:
    """Publishes Fd and the reference ramp on every joint state; records the bridge's ground
    truth, the wrench and the expectation."""

    def __init__(self, context: object) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force import qos
        self.node = Node('arm_force_probe', context=context)
        self.t = 0.0
        self.truth: List[Any] = []
        self.wrench: List[Any] = []
        self.expected: List[Any] = []
        self.status: List[Any] = []
        self.fd = self.node.create_publisher(Float64MultiArray, 'desired_force',
                                             qos.CONTROL_PUB)
        self.ref = self.node.create_publisher(Float64MultiArray, 'reference_position',
                                              qos.CONTROL_PUB)
        self.node.create_subscription(JointState, 'joint_states', self._on_state,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'sim_bridge/ground_truth', self.truth.append,
                                      qos.STATE)
        self.node.create_subscription(WrenchStamped, 'arm_controller/wrench',
                                      self.wrench.append, qos.STATE)
        self.node.create_subscription(JointState, 'expected_torque', self.expected.append,
                                      qos.CONTROL_SUB)
        self.node.create_subscription(JointState, 'arm_controller/status', self.status.append,
                                      qos.STATE)

    def _on_state(self, msg: Any) -> None:
        from std_msgs.msg import Float64MultiArray
        from collab_joint_force.conversions import stamp_to_sec
        self.t = stamp_to_sec(msg.header.stamp)
        self.fd.publish(Float64MultiArray(data=[FD]))
        self.ref.publish(Float64MultiArray(data=[min(SPEED * self.t, REACH)]))

    def force(self) -> float:
        """The true contact force of the newest ground truth [N]."""
        names = list(self.truth[-1].name)
        return float(self.truth[-1].position[names.index('contact_force')])


def test_the_arm_controller_presses_the_plane_with_the_desired_force(
        context: object, executor: object) -> None:
    from collab_joint_force.arm.panda import JOINT_NAMES
    nodes = _nodes(context)
    probe = _Probe(context)
    for node in (*nodes, probe.node):
        executor.add_node(node)
    forces: List[float] = []

    def settled() -> bool:
        if probe.truth:
            forces.append(probe.force())
        return probe.t > 3.0
    assert spin_until(executor, settled, timeout=240.0), f'simulated time {probe.t:.2f} s'
    late = np.array(forces[-200:])
    assert abs(late.mean() - FD) < 0.5, f'true normal force {late.mean():.2f} N, Fd {FD} N'
    assert late.max() < FD + 2.0, f'peak {late.max():.2f} N'
    w = probe.wrench[-1]
    assert w.header.frame_id == 'panda_link0'
    # the plane pushes the flange up (+z) with the contact force; the moment about the flange
    # is small
    assert abs(w.wrench.force.z - FD) < 1.0, w.wrench
    assert abs(w.wrench.force.x) < 1.0 and abs(w.wrench.force.y) < 1.0, w.wrench
    ex = probe.expected[-1]
    assert list(ex.name) == list(JOINT_NAMES) and len(ex.effort) == 7
    st = probe.status[-1]
    assert st.name[0] == 'normal/phase' and len(st.name) == len(st.position)


@pytest.mark.parametrize('overrides, reason', [
    ({'surface_normal': [0.0, 0.0, 0.0]}, 'surface_normal must be 3 finite values'),
    ({'urdf_path': '/nonexistent/arm.urdf'}, 'urdf_path /nonexistent/arm.urdf'),
    ({'joint_names': ['a', 'b']}, "joint(s) ['a', 'b'] not in the URDF"),
])
def test_a_bad_arm_configuration_is_refused_with_its_reason(overrides: dict,
                                                            reason: str) -> None:
    from collab_joint_force.params import defaults
    from collab_joint_force.schemas import arm_controller as ac
    cfg = defaults(ac.SCHEMA)
    assert ac.validate(cfg) == []
    cfg.update(overrides)
    reasons = ac.validate(cfg)
    assert any(reason in r for r in reasons), reasons
