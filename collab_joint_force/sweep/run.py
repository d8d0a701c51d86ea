"""Run sweep cells (ours and the baseline on identical inputs and seeds) and score them.

Each cell runs through :mod:`.offline` (the nodes' cores and input rules without DDS); a
worker pool of spawned processes runs ``jobs`` cells at once.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import time
from typing import Any, Callable, Dict, List, Optional

from collab_joint_force.sweep.grid import Cell

#: the two laws of every cell: scenario variant names (``_defaults.yaml``)
LAWS = ('adaptive', 'constant')


def run_cell(cell: Cell, ours: Optional[Dict[str, Dict[str, Any]]] = None) -> Dict[str, Any]:
    """``{'cell', 'metrics': {law: {metric: value}}, 'info': {law: {...}}, 'wall_s'}``;
    ``ours`` overrides our variant's node parameters (:func:`.grid.scenario`)."""
    from collab_joint_force.scenarios.measures import compute
    from collab_joint_force.sweep.grid import scenario
    from collab_joint_force.sweep.offline import run_offline
    t0 = time.monotonic()
    sc = scenario(cell, ours)
    threshold = float(sc.node_params(sc.ours)['observer'].get('collision_threshold', 0.3))
    metrics: Dict[str, Dict[str, float]] = {}
    info: Dict[str, Dict[str, Any]] = {}
    for law in LAWS:
        r = run_offline(sc, law)
        metrics[law] = compute(r.series, sc.metrics, threshold)
        info[law] = {'gave_up': r.gave_up, 'osc_events': r.osc_events, 'holds': r.holds}
    return {'cell': cell.as_dict(), 'metrics': metrics, 'info': info,
            'wall_s': time.monotonic() - t0}


def run_cells(cells: List[Cell], jobs: int = 1,
              progress: Optional[Callable[[int, int, float], None]] = None,
              ours: Optional[Dict[str, Dict[str, Any]]] = None) -> List[Dict[str, Any]]:
    """Every cell's result, in the order of ``cells``; ``progress(done, total, elapsed)``."""
    t0 = time.monotonic()
    out: List[Optional[Dict[str, Any]]] = [None] * len(cells)
    if jobs <= 1:
        for i, c in enumerate(cells):
            out[i] = run_cell(c, ours)
            if progress:
                progress(i + 1, len(cells), time.monotonic() - t0)
        return [r for r in out if r is not None]
    with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context('spawn')) as pool:
        futs = {pool.submit(run_cell, c, ours): i for i, c in enumerate(cells)}
        done = 0
        for fut in cf.as_completed(futs):
            out[futs[fut]] = fut.result()
            done += 1
            if progress:
                progress(done, len(cells), time.monotonic() - t0)
    return [r for r in out if r is not None]
