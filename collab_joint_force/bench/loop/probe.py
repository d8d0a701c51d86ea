"""The nodes as deployed, plus timestamps: the processes of the loop benchmark.

``python -m collab_joint_force.bench.loop.probe --roles bridge,observer,controller --rate R
--out FILE.npz [--executor events|single]``: builds the real node classes (sim_bridge in
``wall`` mode, observer, impedance_controller) with ``rate`` / ``expected_period`` set for R,
spins them with :func:`collab_joint_force.nodes.runtime.run` (one executor for every role in
the process) and, on SIGINT, writes what it timed to ``FILE.npz``.

``python -m collab_joint_force.bench.loop.probe --stack --out FILE.npz --nodes ... --ros-args
--params-file P``: the composed executable's own ``main`` (:mod:`collab_joint_force.nodes.stack`:
its options, ``--ros-args`` and ``--params-file`` sections, one executor) building these timed
classes in place of the plain ones; the parameters come from the params file, as a user's do.

What is timed (``time.time_ns()``, CLOCK_REALTIME like the stamps, so processes compare):

* bridge: each tick's joint-state stamp (``tick``), the times its publish was called and
  returned (``pre``, ``pub``), and for every ``position_command`` the time the bridge's
  command callback starts (``cmd_cb``) and the command's sequence number (``cmd_seq``, below).
* controller: for its n-th ``position_command`` publish, the stamp of the joint state that
  cycle answered (``key[n]``) and when the publish was called and returned (``pre[n]``,
  ``out[n]``); arrival times of the joint state and the estimate per stamp (``js_in``, ``et_in``).
* observer: arrival of each joint state, call and return of the estimate's publish, per
  stamp.

A command is matched to its joint state exactly: the probed controller writes its publish
counter n into the command's ``layout.data_offset`` (a uint32 the bridge ignores: it reads
``data`` only; the message size does not change), and the bridge reads it back. Nothing is
inferred from timing or values. (The rmw message info would carry the writer's sequence
number, but rclpy 7.1.6's EventsExecutor raises ``SystemError`` on a two-argument
subscription callback here.) The cost is a few list appends per callback.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any, Dict, List

import numpy as np

ROLES = ('bridge', 'observer', 'controller')


def _key(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _msg_key(msg: Any) -> int:
    """The stamp [ns] of a JointState, or of its CDR bytes (raw subscriptions)."""
    if isinstance(msg, bytes):
        return int.from_bytes(msg[4:8], 'little', signed=True) * 1_000_000_000 + \
            int.from_bytes(msg[8:12], 'little')
    return _key(msg.header.stamp)


def _wrap_publish(pub: Any, after: Any, before: List[int]) -> None:
    """Make ``pub.publish(msg)`` append the time to ``before``, publish, then ``after()``."""
    real = pub.publish

    def publish(msg: Any) -> None:
        before.append(time.time_ns())
        real(msg)
        after()
    pub.publish = publish


def make_bridge(overrides: List[Any], decode: str) -> Any:
    from collab_joint_force.nodes.sim_bridge import SimBridge

    class ProbedBridge(SimBridge):
        def __init__(self) -> None:
            super().__init__(parameter_overrides=overrides)
            self.rec: Dict[str, list] = {k: [] for k in ('tick', 'pre', 'pub', 'cmd_cb',
                                                         'cmd_seq')}
            tick, pub = self.rec['tick'], self.rec['pub']
            js = self._js
            _wrap_publish(self.js_pub, lambda: (tick.append(_key(js.header.stamp)),
                                                pub.append(time.time_ns())), self.rec['pre'])

        def _on_command(self, msg: Any) -> None:
            self.rec['cmd_cb'].append(time.time_ns())
            self.rec['cmd_seq'].append(msg.layout.data_offset)
            super()._on_command(msg)
    return ProbedBridge()


def make_observer(overrides: List[Any], decode: str) -> Any:
    from collab_joint_force.nodes.observer import ObserverNode

    class ProbedObserver(ObserverNode):
        def __init__(self) -> None:
            super().__init__(decode=decode, parameter_overrides=overrides)
            self.rec: Dict[str, list] = {k: [] for k in ('in_key', 'in', 'out_key', 'pre',
                                                         'out')}
            out_key, out = self.rec['out_key'], self.rec['out']
            msg = self._out
            _wrap_publish(self.pub, lambda: (out_key.append(_key(msg.header.stamp)),
                                             out.append(time.time_ns())), self.rec['pre'])

        def _on_joint_state(self, msg: Any) -> None:
            self.rec['in'].append(time.time_ns())
            self.rec['in_key'].append(_msg_key(msg))
            super()._on_joint_state(msg)
    return ProbedObserver()


def make_controller(overrides: List[Any], decode: str) -> Any:
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode

    class ProbedController(ImpedanceControllerNode):
        def __init__(self) -> None:
            super().__init__(decode=decode, parameter_overrides=overrides)
            self.rec: Dict[str, list] = {k: [] for k in ('key', 'pre', 'out', 'js_key',
                                                         'js_in', 'et_key', 'et_in')}
            self._probe_key = -1
            key, out = self.rec['key'], self.rec['out']
            _wrap_publish(self.cmd_pub, lambda: (key.append(self._probe_key),
                                                 out.append(time.time_ns())), self.rec['pre'])

        def _publish(self, q_cmd: Any, status: Any, t_stamp_ns: Any) -> None:
            self._probe_key = -1 if t_stamp_ns is None else t_stamp_ns
            self._cmd.layout.data_offset = len(self.rec['key']) & 0xFFFFFFFF
            super()._publish(q_cmd, status, t_stamp_ns)

        def _on_joint_state(self, msg: Any) -> None:
            self.rec['js_in'].append(time.time_ns())
            self.rec['js_key'].append(_msg_key(msg))
            super()._on_joint_state(msg)

        def _on_estimate(self, msg: Any) -> None:
            self.rec['et_in'].append(time.time_ns())
            self.rec['et_key'].append(_msg_key(msg))
            super()._on_estimate(msg)
    return ProbedController()


def overrides_for(role: str, rate: float) -> List[Any]:
    """Parameter overrides of ``role`` for a loop at ``rate`` Hz (wall clock)."""
    from rclpy.parameter import Parameter
    if role == 'bridge':
        return [Parameter('mode', value='wall'), Parameter('rate', value=float(rate))]
    return [Parameter('expected_period', value=1.0 / rate)]


MAKERS = {'bridge': make_bridge, 'observer': make_observer, 'controller': make_controller}
#: node name in the stack -> probe role
STACK_ROLES = {'sim_bridge': 'bridge', 'observer': 'observer',
               'impedance_controller': 'controller'}


def save(nodes: List[Any], out: str) -> None:
    """What the probed ``nodes`` timed, as ``<role>.<key>`` arrays in ``out`` (.npz)."""
    arrays = {f'{n.probe_role}.{k}': np.asarray(v, dtype=np.int64)
              for n in nodes for k, v in n.rec.items()}
    np.savez(out, **arrays)


def stack_main(argv: List[str]) -> int:
    """``[prog, --out FILE, stack options..., --ros-args ...]``: the stack with timed nodes."""
    from collab_joint_force.nodes import stack
    args = list(argv)
    i = args.index('--out')
    out = args[i + 1]
    del args[i:i + 2]
    nodes: List[Any] = []

    def factory(role: str) -> Any:
        def build(ns: argparse.Namespace, **node_kwargs: Any) -> Any:
            node = MAKERS[role]([], ns.decode)
            node.probe_role = role
            nodes.append(node)
            return node
        return build
    code = stack.main(args, {name: factory(role) for name, role in STACK_ROLES.items()})
    if nodes:
        save(nodes, out)
    return code


def main(argv: List[str] | None = None) -> int:
    from collab_joint_force.nodes.runtime import run

    argv = list(sys.argv if argv is None else argv)
    if argv[1:2] == ['--stack']:
        return stack_main(argv[:1] + argv[2:])
    nodes: List[Any] = []
    state: Dict[str, Any] = {}

    def add_args(p: argparse.ArgumentParser) -> None:
        p.add_argument('--roles', default=','.join(ROLES),
                       help='comma-separated: bridge, observer, controller')
        p.add_argument('--rate', type=float, default=500.0)
        p.add_argument('--out', required=True, help='npz written on exit')

    def factory(ns: argparse.Namespace) -> List[Any]:
        state['ns'] = ns
        for role in ns.roles.split(','):
            node = MAKERS[role](overrides_for(role, ns.rate), ns.decode)
            node.probe_role = role
            nodes.append(node)
        return nodes

    profile = os.environ.get('CJF_PROBE_PROFILE')   # cProfile the whole process to this file
    if profile:
        import cProfile
        prof = cProfile.Profile()
        prof.enable()
    code = run(factory, 'Loop benchmark probe: the nodes, timed.', argv, add_args)
    if profile:
        prof.disable()
        prof.dump_stats(f'{profile}.{os.getpid()}')
    if nodes:
        save(nodes, state['ns'].out)
    return code


if __name__ == '__main__':
    sys.exit(main())
