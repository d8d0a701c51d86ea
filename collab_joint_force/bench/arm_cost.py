"""What the 7-joint arm costs per cycle (issue 26, item 6, core part):
``python -m collab_joint_force.bench.arm_cost [--seconds S] [--json]``.

Runs the arm's press (:func:`collab_joint_force.scenarios.arm.press`'s loop: the simulated
Panda, the observer on 7 joints with ``model: urdf``, the force law on the flange's virtual
joint) and times, per 2 ms cycle, in CPU time, each part the nodes would run: the observer's
sample (M, C, G by pinocchio, the second-order update, contact and collision), the mapping
(virtual joint state, the wrench by the damped transposed Jacobian, the expectation back to the
joints), the controller's cycle and the inverse kinematics of its command. The simulated arm's
own step is timed apart (a bridge's cost, not the controller's). The issue's target: observer
+ controller <= 300 us per cycle at 7 joints on this machine.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any, Callable, Dict, List

import numpy as np


#: the children's CPU time [s] of each timed call in progress, innermost last
_STACK: List[float] = []


def _timed(obj: Any, name: str, bucket: List[float]) -> None:
    """Wrap ``obj.name`` so that each call's own CPU time [s] is appended to ``bucket``: the
    time of timed calls inside it is theirs (the arm's cycle calls the mapping, the law's
    cycle and the IK from its inputs' methods), so no part is counted twice."""
    fn: Callable[..., Any] = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        _STACK.append(0.0)
        try:
            return fn(*args, **kwargs)
        finally:
            spent = time.process_time() - t0
            bucket.append(spent - _STACK.pop())
            if _STACK:
                _STACK[-1] += spent
    setattr(obj, name, wrapper)


def arm_costs(seconds: float = 2.0) -> Dict[str, float]:
    """Mean CPU time per cycle [us] of each part (module docstring), over ``seconds`` of a
    10 N press on a still 10000 N/m plane."""
    from collab_joint_force.scenarios import arm as arm_loop
    parts: Dict[str, List[float]] = {k: [] for k in (
        'observer', 'mapping', 'controller', 'ik', 'plant')}
    built: Dict[str, Any] = {}
    real = arm_loop.ArmForceLoop.__init__

    def init(self: Any, *args: Any, **kwargs: Any) -> None:
        real(self, *args, **kwargs)
        built['loop'] = self
        _timed(self.observer, 'sample', parts['observer'])
        for name in ('joint_state', 'desired_force', 'reference', 'estimate', 'contact',
                     'collision'):
            _timed(self.control, name, parts['mapping'])     # the arm's side of each input
            _timed(self.control.cyc, name, parts['controller'])
        _timed(self.control.cyc, 'publish', parts['mapping'])   # the command and expectation
        _timed(self.fmap, 'command', parts['ik'])
        _timed(self.plant, 'step', parts['plant'])
    arm_loop.ArmForceLoop.__init__ = init
    try:
        arm_loop.press(seconds, lambda t: 10.0)
    finally:
        arm_loop.ArmForceLoop.__init__ = real
    cycles = int(round(seconds / 0.002))
    out = {k: 1e6 * float(np.sum(v)) / cycles for k, v in parts.items()}
    out['observer_plus_controller'] = sum(out[k] for k in ('observer', 'mapping',
                                                           'controller', 'ik'))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--seconds', type=float, default=2.0, help='simulated seconds (2)')
    ap.add_argument('--json', action='store_true', help='print JSON')
    args = ap.parse_args()
    costs = arm_costs(args.seconds)
    if args.json:
        print(json.dumps(costs, indent=2))
        return 0
    print('7-joint arm, CPU per 2 ms cycle [us]:')
    for k, v in costs.items():
        print(f'  {k:26s} {v:8.1f}')
    print('  (target: observer + controller <= 300 us)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
