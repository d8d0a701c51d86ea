"""Per-cycle Python cost of each node's hot path, split into its parts, no executor.

``python -m collab_joint_force.bench.node_cost [--cycles N] [--json]``.

The real node classes are built in one context with a matched subscriber of every output
(so each publish pays delivery to a reader, as in the loop), and their callbacks are called
directly with serialized messages, as a raw subscription hands them over. In us per cycle,
median over ``--cycles`` (2000) cycles; 1 joint:

* ``observer``: ``decode`` (:func:`decode_joint_state`), ``arrays``
  (:func:`joint_state_arrays`), ``core`` (:meth:`MomentumObserver.step`), ``encode`` (fill the
  reused output JointState), ``publish`` (rclpy serialization + rmw write), and ``callback``:
  the node's own ``_on_joint_state`` end to end (its sum plus the node's bookkeeping).
* ``controller``: ``decode`` (both inputs), ``arrays`` (joint state + estimate),
  ``cycle`` (:class:`ControlCycle` + the law, without the publish), ``publish`` (fill and
  publish the command, status skipped when nobody listens), ``callback``: ``_on_joint_state``
  + ``_on_estimate`` end to end.
* ``bridge``: ``step`` (plant), ``publish`` (the joint state), ``callback``: the wall tick.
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


def _timed(fn: Callable[..., Any], into: List[int]) -> Callable[..., Any]:
    def wrapper(*args: Any) -> Any:
        t0 = time.perf_counter_ns()
        out = fn(*args)
        into.append(time.perf_counter_ns() - t0)
        return out
    return wrapper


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


def observer_cost(ctx: Any, cycles: int, t0_ns: int) -> Dict[str, float]:
    from collab_joint_force.conversions import decode_joint_state, joint_state_arrays
    from collab_joint_force.nodes.observer import ObserverNode
    obs = ObserverNode(context=ctx)
    parts: Dict[str, List[int]] = {k: [] for k in ('decode', 'arrays', 'core', 'encode',
                                                   'publish', 'callback')}
    try:
        clock = time.perf_counter_ns
        for k in range(cycles):
            data = _joint_state_bytes(t0_ns + k * PERIOD_NS, 0.19, 0.1 * np.sin(k * 0.01))
            a = clock()
            msg = decode_joint_state(data)
            b = clock()
            t, q, qd, tau = joint_state_arrays(msg, obs.matcher)
            c = clock()
            res = obs.core.step(t, q, qd, tau)
            d = clock()
            out = obs._out
            out.header.stamp.sec, out.header.stamp.nanosec = (msg.header.stamp.sec,
                                                              msg.header.stamp.nanosec)
            out.effort = res.r.tolist()
            e = clock()
            obs.pub.publish(out)
            f = clock()
            for name, v in zip(('decode', 'arrays', 'core', 'encode', 'publish'),
                               (b - a, c - b, d - c, e - d, f - e)):
                parts[name].append(v)
        cb = _timed(obs._on_joint_state, parts['callback'])
        for k in range(cycles, 2 * cycles):
            cb(_joint_state_bytes(t0_ns + k * PERIOD_NS, 0.19, 0.1 * np.sin(k * 0.01)))
    finally:
        obs.destroy_node()
    return {k: _median_us(v) for k, v in parts.items()}


def controller_cost(ctx: Any, cycles: int, t0_ns: int) -> Dict[str, float]:
    from collab_joint_force.conversions import (decode_joint_state, estimate_array,
                                                joint_state_arrays, stamp_key)
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    ctrl = ImpedanceControllerNode(context=ctx)
    parts: Dict[str, List[int]] = {k: [] for k in ('decode', 'arrays', 'cycle', 'publish',
                                                   'callback')}
    publish_ns: List[int] = []
    real_publish = ctrl.cyc.publish           # the node's _publish, as the cycle calls it
    ctrl.cyc.publish = _timed(real_publish, publish_ns)
    try:
        clock = time.perf_counter_ns
        for k in range(cycles):
            stamp = t0_ns + k * PERIOD_NS
            js_data = _joint_state_bytes(stamp, 0.19, 0.0)
            et_data = _joint_state_bytes(stamp, 0.0, -0.5)
            a = clock()
            js, et = decode_joint_state(js_data), decode_joint_state(et_data)
            b = clock()
            t, q, qd, _ = joint_state_arrays(js, ctrl.matcher, need=('position',))
            tau = estimate_array(et, ctrl.et_matcher)
            key = stamp_key(js.header.stamp)
            c = clock()
            ctrl.cyc.joint_state(key, t, q, qd)
            ctrl.cyc.estimate(stamp_key(et.header.stamp), tau)
            d = clock()
            pub = publish_ns[-1] if len(publish_ns) > k else 0
            parts['decode'].append(b - a)
            parts['arrays'].append(c - b)
            parts['cycle'].append(d - c - pub)
            parts['publish'].append(pub)
        on_js = ctrl._on_joint_state
        on_et = ctrl._on_estimate
        for k in range(cycles, 2 * cycles):
            stamp = t0_ns + k * PERIOD_NS
            js_data = _joint_state_bytes(stamp, 0.19, 0.0)
            et_data = _joint_state_bytes(stamp, 0.0, -0.5)
            a = time.perf_counter_ns()
            on_js(js_data)
            on_et(et_data)
            parts['callback'].append(time.perf_counter_ns() - a)
    finally:
        ctrl.cyc.publish = real_publish
        ctrl.destroy_node()
    return {k: _median_us(v) for k, v in parts.items()}


def bridge_cost(ctx: Any, cycles: int) -> Dict[str, float]:
    from collab_joint_force.nodes.sim_bridge import SimBridge
    bridge = SimBridge(context=ctx)
    parts: Dict[str, List[int]] = {k: [] for k in ('step', 'publish', 'callback')}
    try:
        bridge._advance = _timed(bridge._advance, parts['step'])
        bridge.js_pub.publish = _timed(bridge.js_pub.publish, parts['publish'])
        tick = _timed(bridge._on_wall_tick, parts['callback'])
        for _ in range(cycles):
            tick()
    finally:
        bridge.destroy_node()
    return {k: _median_us(v) for k, v in parts.items()}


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
