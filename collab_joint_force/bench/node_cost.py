"""Per-cycle Python cost of each node's hot path, split into its parts, no executor.

``python -m collab_joint_force.bench.node_cost [--cycles N] [--json]``.

The real node classes are built in one context with a matched subscriber of every output
(so each publish pays delivery to a reader, as in the loop), and their callbacks are called
directly with serialized messages, as a raw subscription hands them over. The functions the
node calls are wrapped with timers where it calls them, so the parts follow the node's code:
``decode`` (:func:`decode_joint_state`), ``arrays`` (:func:`joint_state_arrays`,
:func:`estimate_array`), ``core`` (the observer's or the law's ``step``), ``publish``
(``Publisher.publish``: serialization if handed a message, and the rmw write), ``step`` (the
bridge's plant), ``callback`` (the cycle's callbacks end to end) and ``node`` (callback minus
the parts: the wrapper's own work, filling and serializing messages, bookkeeping). In us per
cycle, median over ``--cycles`` (2000); 1 joint; the wrappers add ~0.1 us per part.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable, Dict, List

import numpy as np

PERIOD_NS = 2_000_000


def _median_us(samples: List[int]) -> float:
    return round(float(np.median(samples)) * 1e-3, 1) if samples else float('nan')


def _joint_state_bytes(stamp_ns: int, q: float, effort: float) -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    js = JointState()
    js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    js.name = ['joint1']
    js.position, js.velocity, js.effort = [q], [0.0], [effort]
    return serialize_message(js)


def _sinks(ctx: Any) -> Any:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from collab_joint_force import qos
    sink = Node('node_cost_sink', context=ctx)
    for topic, typ in (('joint_states', JointState), ('external_torque', JointState),
                       ('position_command', Float64MultiArray)):
        sink.create_subscription(typ, topic, lambda m: None, qos.CONTROL_SUB, raw=True)
    return sink


class Parts:
    """Time spent per cycle in wrapped functions, by part name."""

    def __init__(self, names: List[str]) -> None:
        self.names = names
        self.acc = dict.fromkeys(names, 0)
        self.samples: Dict[str, List[int]] = {k: [] for k in names + ['callback', 'node']}

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        acc = self.acc

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter_ns()
            out = fn(*args, **kwargs)
            acc[name] += time.perf_counter_ns() - t0
            return out
        return wrapper

    def cycle(self, callback: Callable[[], Any]) -> None:
        """Run one cycle's callbacks; record each part, the whole, and the rest ('node')."""
        t0 = time.perf_counter_ns()
        callback()
        total = time.perf_counter_ns() - t0
        for k in self.names:
            self.samples[k].append(self.acc[k])
            self.acc[k] = 0
        self.samples['callback'].append(total)
        self.samples['node'].append(total - sum(self.samples[k][-1] for k in self.names))

    def medians(self) -> Dict[str, float]:
        return {k: _median_us(v) for k, v in self.samples.items()}


def _patch(module: Any, names: List[str], parts: Parts) -> Dict[str, Any]:
    """Wrap the functions ``names`` as ``module`` calls them; the originals, to restore."""
    saved = {n: getattr(module, n) for n in names}
    for n in names:
        part = 'decode' if n == 'decode_joint_state' else 'arrays'
        setattr(module, n, parts.wrap(part, saved[n]))
    return saved


def observer_cost(ctx: Any, cycles: int, t0_ns: int) -> Dict[str, float]:
    """``decode`` / ``arrays`` / ``core`` / ``publish`` as the node calls them; ``node``: the
    rest of its callback (filling and serializing the output, bookkeeping)."""
    from collab_joint_force.nodes import observer as mod
    obs = mod.ObserverNode(context=ctx)
    parts = Parts(['decode', 'arrays', 'core', 'publish'])
    saved = _patch(mod, ['decode_joint_state', 'joint_state_arrays'], parts)
    try:
        obs.core.step = parts.wrap('core', obs.core.step)
        obs.pub.publish = parts.wrap('publish', obs.pub.publish)
        for k in range(cycles):
            data = _joint_state_bytes(t0_ns + k * PERIOD_NS, 0.19, 0.1 * np.sin(k * 0.01))
            parts.cycle(lambda: obs._on_joint_state(data))
    finally:
        for n, fn in saved.items():
            setattr(mod, n, fn)
        obs.destroy_node()
    return parts.medians()


def controller_cost(ctx: Any, cycles: int, t0_ns: int) -> Dict[str, float]:
    """The joint state and the estimate of one stamp: ``decode`` (both), ``arrays`` (both),
    ``core`` (the law), ``publish``; ``node``: the rest (pairing, watchdog, serializing)."""
    from collab_joint_force.nodes import impedance_controller as node
    from collab_joint_force.schemas import impedance_controller as mod   # its decoder's home
    ctrl = node.ImpedanceControllerNode(context=ctx)
    parts = Parts(['decode', 'arrays', 'core', 'publish'])
    saved = _patch(mod, ['decode_joint_state', 'joint_state_arrays', 'estimate_array'], parts)
    try:
        ctrl.core.step = parts.wrap('core', ctrl.core.step)
        ctrl.cmd_pub.publish = parts.wrap('publish', ctrl.cmd_pub.publish)
        for k in range(cycles):
            stamp = t0_ns + k * PERIOD_NS
            js = _joint_state_bytes(stamp, 0.19, 0.0)
            et = _joint_state_bytes(stamp, 0.0, -0.5)
            parts.cycle(lambda: (ctrl._on_joint_state(js), ctrl._on_estimate(et)))
    finally:
        for n, fn in saved.items():
            setattr(mod, n, fn)
        ctrl.destroy_node()
    return parts.medians()


def bridge_cost(ctx: Any, cycles: int) -> Dict[str, float]:
    """A wall tick one period after the last: ``step`` (the plant), ``publish`` (the joint
    state); ``node``: the rest (measuring, filling, serializing)."""
    from collab_joint_force.nodes.sim_bridge import SimBridge
    bridge = SimBridge(context=ctx)
    parts = Parts(['step', 'publish'])
    try:
        bridge._advance = parts.wrap('step', bridge._advance)
        bridge.js_pub.publish = parts.wrap('publish', bridge.js_pub.publish)
        clock = bridge.get_clock()
        for _ in range(cycles):
            bridge._wall_last = clock.now().nanoseconds * 1e-9 - bridge.period
            parts.cycle(bridge._on_wall_tick)
    finally:
        bridge.destroy_node()
    return parts.medians()


def node_costs(cycles: int = 2000) -> Dict[str, Dict[str, float]]:
    """Per-cycle cost [us] of each node's hot path, by part (module docstring)."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    sink = None
    try:
        sink = _sinks(ctx)
        t0_ns = time.time_ns()
        return {'observer': observer_cost(ctx, cycles, t0_ns),
                'controller': controller_cost(ctx, cycles, t0_ns),
                'bridge': bridge_cost(ctx, cycles)}
    finally:
        if sink is not None:
            sink.destroy_node()
        ctx.try_shutdown()


def format_node_costs(res: Dict[str, Dict[str, float]]) -> str:
    return '\n'.join(f'  {node:<11} ' + '  '.join(f'{k} {v:g}' for k, v in parts.items())
                     for node, parts in res.items())


def main(argv: List[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m collab_joint_force.bench.node_cost',
                                 description=__doc__.splitlines()[0])
    ap.add_argument('--cycles', type=int, default=2000)
    ap.add_argument('--json', action='store_true')
    ns = ap.parse_args(argv)
    res = node_costs(ns.cycles)
    print(json.dumps(res, indent=2) if ns.json else format_node_costs(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
