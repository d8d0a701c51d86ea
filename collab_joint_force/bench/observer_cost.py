"""Per-step cost of the momentum observers: ``python -m collab_joint_force.bench.observer_cost``.

Times :meth:`MomentumObserver.step` (model calls, discretization, contact detection) for the
paper's single joint and a 7-joint chain, orders 1 and 2, with a fixed dt (transition matrix
cached) and a jittered dt (recomputed every step). Also times the bare model calls
(M, C, G) so the observer's own share is visible. Prints a table, or JSON with ``--json``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from collab_joint_force.core.dynamics import GRAVITY, RigidBodyModel, SingleJoint
from collab_joint_force.core.observer.momentum import MomentumObserver, ObserverParams


class DiagonalChain(RigidBodyModel):
    """Toy n-joint model: ``M = M0 + diag(alpha cos q)`` (M0 random SPD), ``C = M' / 2``."""

    def __init__(self, n: int = 7, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        a = rng.standard_normal((n, n)) * 0.1
        self.n = n
        self.m0 = a @ a.T + np.diag(rng.uniform(0.5, 1.5, n))
        self.alpha = rng.uniform(0.05, 0.2, n)
        self.g0 = rng.uniform(1.0, 10.0, n)

    def inertia(self, q: np.ndarray) -> np.ndarray:
        return self.m0 + np.diag(self.alpha * np.cos(q))

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.diag(-0.5 * self.alpha * np.sin(q) * qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.g0 * GRAVITY / 10.0 * np.cos(q)


def _inputs(n: int, steps: int, jitter: bool, seed: int = 1) -> tuple:
    rng = np.random.default_rng(seed)
    dt = rng.uniform(1.5e-3, 2.5e-3, steps) if jitter else np.full(steps, 2e-3)
    t = np.cumsum(dt)
    q = 0.3 + 0.5 * np.sin(np.outer(t, np.linspace(1.0, 2.0, n)))
    qd = 0.5 * np.cos(np.outer(t, np.linspace(1.0, 2.0, n)))
    tau = rng.standard_normal((steps, n))
    return t, q, qd, tau


def bench_step(model: RigidBodyModel, order: int, jitter: bool, steps: int) -> float:
    """Median-of-3 mean wall time of one ``step`` [us]."""
    t, q, qd, tau = _inputs(model.n, steps, jitter)
    runs = []
    for _ in range(3):
        obs = MomentumObserver(model, ObserverParams(order=order))
        step = obs.step
        t0 = time.perf_counter()
        for k in range(steps):
            step(t[k], q[k], qd[k], tau[k])
        runs.append((time.perf_counter() - t0) / steps * 1e6)
    return float(np.median(runs))


def bench_model(model: RigidBodyModel, steps: int) -> float:
    """Mean wall time of the M, C, G calls and products one step needs [us]."""
    _, q, qd, _ = _inputs(model.n, steps, False)
    t0 = time.perf_counter()
    for k in range(steps):
        model.inertia(q[k]) @ qd[k]
        model.coriolis(q[k], qd[k]).T @ qd[k] - model.gravity(q[k])
    return (time.perf_counter() - t0) / steps * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--steps', type=int, default=20000)
    ap.add_argument('--json', action='store_true', help='print JSON instead of a table')
    args = ap.parse_args(argv)
    rows = []
    for name, model in (('single joint', SingleJoint()), ('7-joint chain', DiagonalChain(7))):
        model_us = bench_model(model, args.steps)
        for order in (2, 1):
            for jitter in (False, True):
                rows.append({'model': name, 'joints': model.n, 'order': order,
                             'dt': 'jitter 1.5-2.5 ms' if jitter else 'fixed 2 ms',
                             'step_us': round(bench_step(model, order, jitter, args.steps), 2),
                             'model_calls_us': round(model_us, 2)})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    head = f"{'model':<14} {'n':>2} {'order':>5} {'dt':<18} {'step us':>8} {'M,C,G us':>9}"
    print(head)
    print('-' * len(head))
    for r in rows:
        print(f"{r['model']:<14} {r['joints']:>2} {r['order']:>5} {r['dt']:<18} "
              f"{r['step_us']:>8.2f} {r['model_calls_us']:>9.2f}")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
