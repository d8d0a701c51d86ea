"""``arm_controller``: the end-effector force law of an n-joint arm (issue 26, item 3).

The ``impedance_controller`` node (its inputs, rules, reactions, diagnostics and ``~/reset``)
with the law on the flange's virtual joint
(:class:`~collab_joint_force.arm.force_cycle.ArmForceCycle`): ``joint_states``,
``external_torque``, ``collision`` and ``contact`` as the joint controller takes them, one entry
per arm joint (the observer with ``model: urdf``); ``desired_force`` (std_msgs/Float64MultiArray,
one value: the normal force [N]) and ``reference_position`` (one value: the flange's distance
along the pressing direction from its pose at start [m]; without it the flange holds that pose
until a desired force brings it into contact at the law's approach). Publishes
``position_command`` (one angle per joint), ``expected_torque`` (per joint), ``~/wrench``
(geometry_msgs/WrenchStamped: the flange's external wrench estimate from the joints' through
the damped transposed Jacobian, base axes, ``frame_id`` the URDF's root link, the joint state's
stamp), and ``~/status`` / ``~/environment`` of the virtual joint (``normal/<field>``).
Parameters: :mod:`collab_joint_force.schemas.arm_controller`.
"""

from __future__ import annotations

import sys
from typing import Any, List, Optional

from geometry_msgs.msg import WrenchStamped
import numpy as np

from collab_joint_force import qos
from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
from collab_joint_force.nodes.runtime import run
from collab_joint_force.params import Config
from collab_joint_force.schemas import arm_controller as ac
from collab_joint_force.schemas.arm_controller import SCHEMA, validate


class ArmControllerNode(ImpedanceControllerNode):
    """The end-effector controller; ``node_kwargs`` go to rclpy's Node."""

    SCHEMA = SCHEMA
    validate = staticmethod(validate)

    def __init__(self, node_name: str = 'arm_controller', decode: str = 'cdr',
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, decode, **node_kwargs)
        self._wrench = WrenchStamped()
        self._wrench.header.frame_id = self.cyc.model.root_frame
        self.wrench_pub = self.create_publisher(WrenchStamped, '~/wrench', qos.STATE)

    def _make_core(self, cfg: Config) -> Any:
        return ac.build_controller(cfg)

    def _law_config(self, cfg: Config) -> Any:
        return ac.law_config(cfg)

    def _make_cycle(self, cfg: Config) -> tuple:
        cyc = ac.build_cycle(cfg, self.params, self.core, self._now, self._publish_arm,
                             self._reject, self._log_transition)
        return cyc, ac.inputs(cyc, cfg, self._reject), [ac.VIRTUAL_JOINT]

    def _publish_arm(self, q_cmd: np.ndarray, status: Any, t_stamp_ns: Optional[int],
                     expected: np.ndarray, wrench: np.ndarray) -> None:
        self._publish(q_cmd, status, t_stamp_ns, expected)
        if t_stamp_ns is None or not np.isfinite(wrench).all() or \
                not self.wrench_pub.get_subscription_count():
            return   # nobody listens (volatile: nobody could later), as ~/status
        w = self._wrench
        w.header.stamp = self._status.header.stamp
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = (float(v) for v in wrench[:3])
        w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = (float(v)
                                                                   for v in wrench[3:])
        self.wrench_pub.publish(w)


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force arm_controller [--ros-args ...]``."""
    return run(lambda ns: ArmControllerNode(decode=ns.decode),
               'End-effector force controller of an n-joint arm.', argv)


if __name__ == '__main__':
    sys.exit(main())
