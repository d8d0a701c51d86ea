"""The ROS floor of the loop benchmark: the loop's three hops over rclpy, no computation.

``python -m collab_joint_force.bench.loop.ros_floor --role bridge|relay1|relay2 --rate R
--out F.npz [runtime options]``: the same topics, message types and QoS as the real loop
(``joint_states`` and ``external_torque`` as sensor_msgs/JointState, ``position_command`` as
std_msgs/Float64MultiArray; :mod:`collab_joint_force.qos`), the same runtime
(:func:`collab_joint_force.nodes.runtime.run`: executor, GC, timer slack), but every callback
only copies the stamp on: the bridge's wall timer publishes a one-joint JointState, relay1
republishes its stamp as ``external_torque``, relay2 answers with a command carrying the stamp
in ``data`` ([sec, nanosec]). The figures of this loop are what rclpy and the DDS cost on this
machine; the real loop's, minus these, are what the nodes' own work costs.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Dict, List, Optional

import numpy as np

ROLES = ('bridge', 'relay1', 'relay2')


def make_node(role: str, rate: float) -> Any:
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from collab_joint_force import qos

    class Hop(Node):
        def __init__(self) -> None:
            super().__init__(f'floor_{role}')
            self.rec: Dict[str, List[int]] = {'tick': [], 'cmd_cb': [], 'cmd_key': []}
            if role == 'bridge':
                self.js = JointState()
                self.js.name = ['joint1']
                self.pub = self.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
                self.create_subscription(Float64MultiArray, 'position_command', self.on_cmd,
                                         qos.CONTROL_SUB)
                self.create_timer(1.0 / rate, self.on_tick,
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
            elif role == 'relay1':
                self.out = JointState()
                self.out.name = ['joint1']
                self.pub = self.create_publisher(JointState, 'external_torque', qos.CONTROL_PUB)
                self.create_subscription(JointState, 'joint_states', self.on_js,
                                         qos.CONTROL_SUB)
            else:
                self.cmd = Float64MultiArray()
                self.pub = self.create_publisher(Float64MultiArray, 'position_command',
                                                 qos.CONTROL_PUB)
                self.create_subscription(JointState, 'external_torque', self.on_et,
                                         qos.CONTROL_SUB)

        def on_tick(self) -> None:
            ns = self.get_clock().now().nanoseconds
            st = self.js.header.stamp
            st.sec, st.nanosec = divmod(ns, 1_000_000_000)
            self.js.position = [0.0]
            self.js.velocity = [0.0]
            self.js.effort = [0.0]
            self.pub.publish(self.js)
            self.rec['tick'].append(ns)

        def on_cmd(self, msg: Any) -> None:
            self.rec['cmd_cb'].append(time.time_ns())
            sec, nsec = msg.data
            self.rec['cmd_key'].append(int(sec) * 1_000_000_000 + int(nsec))

        def on_js(self, msg: Any) -> None:
            self.out.header.stamp = msg.header.stamp
            self.out.effort = [0.0]
            self.pub.publish(self.out)

        def on_et(self, msg: Any) -> None:
            st = msg.header.stamp
            self.cmd.data = [float(st.sec), float(st.nanosec)]
            self.pub.publish(self.cmd)
    return Hop()


def main(argv: Optional[List[str]] = None) -> int:
    from collab_joint_force.nodes.runtime import run
    nodes: List[Any] = []
    state: Dict[str, Any] = {}

    def add_args(p: argparse.ArgumentParser) -> None:
        p.add_argument('--role', choices=ROLES, required=True)
        p.add_argument('--rate', type=float, default=500.0)
        p.add_argument('--out', required=True)

    def factory(ns: argparse.Namespace) -> Any:
        state['ns'] = ns
        nodes.append(make_node(ns.role, ns.rate))
        return nodes[0]

    code = run(factory, 'ROS floor of the loop benchmark.', argv, add_args)
    if nodes and state['ns'].role == 'bridge':
        np.savez(state['ns'].out, **{f'bridge.{k}': np.asarray(v, dtype=np.int64)
                                     for k, v in nodes[0].rec.items()})
    return code


if __name__ == '__main__':
    sys.exit(main())
