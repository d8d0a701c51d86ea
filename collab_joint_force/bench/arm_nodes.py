"""What the 7-joint arm's nodes cost per cycle, composed in one process (issue 26, item 6):
``python -m collab_joint_force.bench.arm_nodes [--seconds S] [--executor events|single]
[--json]``.

``sim_bridge`` (``robot: panda``, lockstep), the ``observer`` (``model: urdf``) and the
``arm_controller`` in one executor, a probe publishing the desired force (10 N) and the
flange's reference into the plane, for ``--seconds`` of simulated time at 2 ms. Every
callback of each node is timed in CPU time (its subscriptions', timers' and services'
callbacks, wrapped where the executor calls them), and the whole process's CPU time (the
executor and the DDS threads included) is divided by the cycles. The composed loop can hold a
period only if its CPU per cycle is below it on the core it runs on: that is the bound this
prints against 500 Hz (2000 us) and 1 kHz (1000 us), with the bridge apart (a real arm's drives
are not simulated in the controller's process).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable, Dict, List, Optional


def _wrap(node: Any, bucket: List[float]) -> None:
    """Time every callback of ``node`` (CPU [s]) into ``bucket``."""
    for entity in list(node.subscriptions) + list(node.timers) + list(node.services):
        fn: Callable[..., Any] = entity.callback

        def timed(*args: Any, _fn: Callable[..., Any] = fn) -> Any:
            t0 = time.process_time()
            try:
                return _fn(*args)
            finally:
                bucket.append(time.process_time() - t0)
        entity.callback = timed


def arm_node_costs(seconds: float = 2.0, executor: str = 'events') -> Dict[str, float]:
    """CPU per 2 ms cycle [us] of each node's callbacks, the process and the bound (module
    docstring)."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from collab_joint_force import qos
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf
    from collab_joint_force.conversions import stamp_to_sec
    from collab_joint_force.nodes.arm_controller import ArmControllerNode
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.runtime import make_executor
    from collab_joint_force.nodes.sim_bridge import SimBridge
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    ex = make_executor(executor, context=ctx)
    nodes: List[Any] = []
    try:
        bridge = SimBridge(context=ctx, parameter_overrides=[
            Parameter('robot', value='panda'), Parameter('mode', value='lockstep'),
            Parameter('lockstep_timeout', value=0.01),
            Parameter('surface_stiffness', value=1e4)])
        observer = ObserverNode(context=ctx, parameter_overrides=[
            Parameter('model', value='urdf'), Parameter('robot_description', value=panda_urdf()),
            Parameter('joint_names', value=list(JOINT_NAMES))])
        ctrl = ArmControllerNode(context=ctx)
        probe = Node('arm_nodes_probe', context=ctx)
        nodes = [bridge, observer, ctrl, probe]
        clock = {'t': 0.0, 'cycles': 0}
        fd = probe.create_publisher(Float64MultiArray, 'desired_force', qos.CONTROL_PUB)
        ref = probe.create_publisher(Float64MultiArray, 'reference_position', qos.CONTROL_PUB)

        def on_state(msg: Any) -> None:
            clock['t'] = stamp_to_sec(msg.header.stamp)
            clock['cycles'] += 1
            fd.publish(Float64MultiArray(data=[10.0]))
            ref.publish(Float64MultiArray(data=[min(0.0025 * clock['t'], 0.0045)]))
        probe.create_subscription(JointState, 'joint_states', on_state, qos.CONTROL_SUB)
        buckets: Dict[str, List[float]] = {'bridge': [], 'observer': [], 'controller': []}
        for name, node in (('bridge', bridge), ('observer', observer), ('controller', ctrl)):
            _wrap(node, buckets[name])
        for node in nodes:
            ex.add_node(node)
        while clock['t'] < 0.5:            # warm-up: the contact made, the caches filled
            ex.spin_once(timeout_sec=0.05)
        for b in buckets.values():
            b.clear()
        c0, cpu0, wall0 = clock['cycles'], time.process_time(), time.monotonic()
        while clock['t'] < 0.5 + seconds:
            ex.spin_once(timeout_sec=0.05)
        cycles = clock['cycles'] - c0
        out = {k: 1e6 * sum(v) / cycles for k, v in buckets.items()}
        out['process'] = 1e6 * (time.process_time() - cpu0) / cycles
        out['wall'] = 1e6 * (time.monotonic() - wall0) / cycles
        out['observer_plus_controller'] = out['observer'] + out['controller']
        # the process's CPU beyond the callbacks (executor, DDS), shared out by callback time
        rest = out['process'] - sum(out[k] for k in buckets)
        share = out['observer_plus_controller'] / max(sum(out[k] for k in buckets), 1e-9)
        out['controller_side_with_overhead'] = out['observer_plus_controller'] + rest * share
        out['max_rate_hz'] = 1e6 / out['controller_side_with_overhead']
        out['cycles'] = cycles
        return out
    finally:
        for node in reversed(nodes):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()
        ctx.try_shutdown()


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m collab_joint_force.bench.arm_nodes',
                                 description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=2.0, help='simulated seconds (2)')
    ap.add_argument('--executor', choices=('events', 'single'), default='events')
    ap.add_argument('--json', action='store_true', help='print JSON')
    ns = ap.parse_args(argv)
    res = arm_node_costs(ns.seconds, ns.executor)
    if ns.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f'7-joint arm through the nodes, one process ({ns.executor} executor), CPU per 2 ms '
          f"cycle [us] over {res['cycles']} cycles:")
    for k in ('bridge', 'observer', 'controller', 'process', 'wall',
              'controller_side_with_overhead'):
        print(f'  {k:32s} {res[k]:8.1f}')
    rate = res['max_rate_hz']
    print(f'  the observer and the controller with their share of the executor and DDS need '
          f"{res['controller_side_with_overhead']:.0f} us a cycle: at most {rate:.0f} Hz on "
          f"one core (500 Hz: {'holds' if rate >= 500 else 'cannot hold'}, 1 kHz: "
          f"{'holds' if rate >= 1000 else 'cannot hold'})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
