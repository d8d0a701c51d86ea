"""Per-step cost of the loop's pieces, no ROS graph.

``python -m collab_joint_force.bench.core_cost [--json]``.

For 1 joint (the paper's) and 7 joints (:class:`.observer_core.DiagonalChain`), in us per
call (median of 3 runs):

* ``observer``: :meth:`MomentumObserver.step` (second order, fixed 2 ms dt), via
  :func:`.observer_core.bench_step`;
* ``controller``: :meth:`ImpedanceController.step` (the shipped adaptive law, in contact,
  Fd = 2 Nm with a noisy estimate);
* ``plant`` (1 joint only): :meth:`FlexibleJointPlant.step` + ``measure`` + ``truth``;
* message conversion, as the nodes do it: ``js_build`` (stamp + position/velocity/effort
  lists into a reused JointState), ``js_parse`` (:func:`joint_state_arrays`), ``js_serialize``
  / ``js_deserialize`` (rclpy's C conversion + CDR, what every publish / take pays),
  ``cmd_build`` / ``cmd_parse`` (Float64MultiArray).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any, Callable, Dict

import numpy as np


def _time(fn: Callable[[int], Any], steps: int) -> float:
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        for k in range(steps):
            fn(k)
        runs.append((time.perf_counter() - t0) / steps * 1e6)
    return round(float(np.median(runs)), 2)


def controller_step(n: int, steps: int) -> float:
    from collab_joint_force.core.law.controller import ImpedanceController
    from collab_joint_force.core.law.config import ImpedanceConfig
    ctl = ImpedanceController(ImpedanceConfig(), n, 0.25, 1)
    ctl.reset(np.full(n, 0.3))
    rng = np.random.default_rng(0)
    tau = -2.0 + 0.05 * rng.standard_normal((steps, n))
    q = 0.3 + 1e-4 * rng.standard_normal((steps, n))
    qd = np.zeros(n)
    fd = np.full(n, 2.0)
    qr = np.full(n, 0.31)
    flag = np.ones(n, dtype=bool)
    step = ctl.step
    return _time(lambda k: step(0.002, q[k], qd, tau[k], flag, fd, qr), steps)


def plant_step(steps: int) -> float:
    from collab_joint_force.core.sim.environment import Surface
    from collab_joint_force.core.sim.plant import FlexibleJointPlant, PlantConfig
    plant = FlexibleJointPlant(PlantConfig(), Surface(position=0.2, stiffness=10000.0), None)
    plant.reset(0.19)

    def one(k: int) -> None:
        plant.step(0.002, 0.21)
        plant.measure()
        plant.truth()
    return _time(one, steps)


def conversion(n: int, steps: int) -> Dict[str, float]:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from collab_joint_force.conversions import (JointMatcher, float_array, joint_state_arrays,
                                                sec_to_stamp)
    names = [f'joint{i + 1}' for i in range(n)]
    js = JointState()
    js.name = list(names)
    vals = [0.1 * i for i in range(n)]

    def build(k: int) -> None:
        sec_to_stamp(1000.0 + k * 0.002, js.header.stamp)
        js.position = vals
        js.velocity = vals
        js.effort = vals
    out = {'js_build': _time(build, steps)}
    build(1)
    matcher = JointMatcher(names)
    out['js_parse'] = _time(lambda k: joint_state_arrays(js, matcher), steps)
    out['js_serialize'] = _time(lambda k: serialize_message(js), steps)
    raw = serialize_message(js)
    out['js_deserialize'] = _time(lambda k: deserialize_message(raw, JointState), steps)
    cmd = Float64MultiArray()
    arr = np.asarray(vals)
    out['cmd_build'] = _time(lambda k: setattr(cmd, 'data', arr.tolist()), steps)
    out['cmd_parse'] = _time(lambda k: float_array(cmd, n, 'position_command'), steps)
    return out


def core_costs(steps: int = 5000) -> Dict[str, Dict[str, float]]:
    """``{"1": {...}, "7": {...}}`` of the module docstring, us per call."""
    from collab_joint_force.bench.observer_cost import DiagonalChain, bench_step
    from collab_joint_force.core.dynamics import SingleJoint
    out: Dict[str, Dict[str, float]] = {}
    for n, model in ((1, SingleJoint()), (7, DiagonalChain(7))):
        row = {'observer': round(bench_step(model, 2, False, steps), 2),
               'controller': controller_step(n, steps)}
        if n == 1:
            row['plant'] = plant_step(steps)
        row.update(conversion(n, steps))
        out[str(n)] = row
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--steps', type=int, default=5000)
    ap.add_argument('--json', action='store_true')
    ns = ap.parse_args(argv)
    res = core_costs(ns.steps)
    if ns.json:
        print(json.dumps(res, indent=2))
    else:
        print(format_costs(res))
    return 0


def format_costs(res: Dict[str, Dict[str, float]]) -> str:
    keys = list(res['1'])
    heads = [f'{n} joint' + ('s' if n != '1' else '') for n in res]
    lines = [f"{'us per call':<16}" + ''.join(f'{h:>10}' for h in heads)]
    for k in keys:
        lines.append(f'{k:<16}' + ''.join(f"{res[n].get(k, float('nan')):>10.1f}" for n in res))
    return '\n'.join(lines)


if __name__ == '__main__':
    raise SystemExit(main())
