"""The sweep's arm row (issue 26, item 5): the end-effector force law on the simulated Panda
over a few surfaces, ours beside the constant-impedance baseline, against the bound.

Cells: a plane of {3000, 10000, 30000} N/m under the flange, still or moving 2 mm at 0.3 Hz
along its normal (from 2 s, after the contact is made), Fd = 10 N, the arm press's approach
(:func:`collab_joint_force.scenarios.arm.press`, 6 s). Per cell and law: the mean ``|ef|``
from 1 s after the first contact (``steady_ef``; on the moving cells the moving part),
the peak force, the samples with the contact lost; ours / baseline; and the bound of the
single joint's sweep (:mod:`.bound`) for the flange: a predictor over the loop's delay
``tau`` leaves ``(1/2) a_max tau^2`` of the motion, ``a_max = A w^2``, times ``k``:

    bound = (1/2) A w^2 tau^2 k     [N]

with ``tau`` the single joint's configured delays (the observer's lag, the servo's measured
lag, the law's estimate age, :func:`.bound.delays` of the node defaults): the arm's joints run
the same servo and observer gains. The class is :func:`.bound.classify` of ``2 bound / Fd``
(the contact is lost when the error reaches Fd, the single joint's rule). Targets (issue 26):
moving, ours <= 2x the bound with no contact loss; ours <= 0.5x the baseline on every cell.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List

import numpy as np

STIFFNESS = (3000.0, 10000.0, 30000.0)
FD = 10.0                   # N
DURATION = 6.0              # s
AMPLITUDE, FREQ = 0.002, 0.3   # m, Hz


def cells() -> List[Dict[str, Any]]:
    """The row's cells: name, stiffness [N/m], motion spec (0: still)."""
    from collab_joint_force.scenarios.arm_demo import MOVING
    assert MOVING['amplitude'] == AMPLITUDE and MOVING['freq_hz'] == FREQ
    return [{'name': f'arm_k{int(k)}_{m}', 'stiffness': k,
             'motion': dict(MOVING) if m == 'moving' else 0.0}
            for k in STIFFNESS for m in ('still', 'moving')]


def tau() -> float:
    """The loop's delay [s] of the node defaults (the single joint's, :func:`.bound.delays`)."""
    from collab_joint_force.params import defaults
    from collab_joint_force.schemas import schema_module
    from collab_joint_force.sweep.bound import delays
    cfg = {n: defaults(schema_module(n).SCHEMA)
           for n in ('sim_bridge', 'observer', 'impedance_controller')}
    return delays(cfg).total


def _metrics(r: Any, moving: bool) -> Dict[str, float]:
    tc = r.contact_start()
    if not math.isfinite(tc):
        return {'steady_ef': math.inf, 'peak_force': 0.0, 'contact_lost': math.inf}
    from collab_joint_force.scenarios.arm_demo import MOVING
    start = max(tc + 1.0, MOVING['start']) if moving else tc + 1.0
    late = r.t >= start
    return {'steady_ef': float(np.abs(r.force - r.desired)[late].mean()),
            'peak_force': float(np.max(r.force)),
            'contact_lost': float(np.sum(r.force[r.t >= tc] <= 0.0))}


def run_cell(cell: Dict[str, Any], t_delay: float) -> Dict[str, Any]:
    """Ours and the baseline on one cell, scored (module docstring)."""
    from collab_joint_force.scenarios.arm import press
    from collab_joint_force.scenarios.arm_demo import BASELINE
    from collab_joint_force.sweep.bound import classify
    moving = bool(cell['motion'])
    out: Dict[str, Any] = {'name': cell['name'], 'stiffness': cell['stiffness'],
                           'moving': moving}
    for law, params in (('ours', None), ('baseline', BASELINE)):
        r = press(DURATION, lambda t: FD, stiffness=cell['stiffness'], motion=cell['motion'],
                  law=params)
        out[law] = _metrics(r, moving)
    w = 2.0 * math.pi * FREQ
    bound = 0.5 * AMPLITUDE * w * w * t_delay ** 2 * cell['stiffness'] if moving else 0.0
    out['bound_N'] = bound
    out['class'] = classify(2.0 * bound / FD) if moving else 'still'
    o, b = out['ours']['steady_ef'], out['baseline']['steady_ef']
    out['vs_baseline'] = o / b if b > 0 else math.inf
    out['vs_bound'] = o / bound if bound > 0 else math.nan
    return out


def run(progress: Any = None) -> Dict[str, Any]:
    """Every cell (``progress(done, total)`` after each) and the row's targets."""
    t_delay = tau()
    rows = []
    cs = cells()
    for i, c in enumerate(cs):
        rows.append(run_cell(c, t_delay))
        if progress is not None:
            progress(i + 1, len(cs))
    moving = [r for r in rows if r['moving'] and r['class'] == 'feasible']
    targets = [
        {'target': 'arm: feasible moving cells <= 2x the bound, no contact lost',
         'passed': all(r['vs_bound'] <= 2.0 and r['ours']['contact_lost'] == 0
                       for r in moving),
         'worst': max((r['vs_bound'] for r in moving), default=math.nan)},
        {'target': 'arm: ours <= 0.5x the baseline on every cell',
         'passed': all(r['vs_baseline'] <= 0.5 for r in rows),
         'worst': max(r['vs_baseline'] for r in rows)},
    ]
    return {'tau_s': t_delay, 'fd_N': FD, 'cells': rows, 'targets': targets}


def table(row: Dict[str, Any]) -> str:
    """The row as a markdown table and its targets."""
    lines = [f"Arm row (Panda, Fd = {row['fd_N']:g} N, tau = {1e3 * row['tau_s']:.1f} ms):", '',
             '| cell | class | ours steady \\|ef\\| [N] | baseline [N] | ours / baseline | '
             'bound [N] | ours / bound | peak ours [N] | contact lost ours |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in row['cells']:
        o, b = r['ours'], r['baseline']
        bound = f"{r['bound_N']:.3f}" if r['moving'] else '-'
        ratio = f"{r['vs_bound']:.1f}x" if r['moving'] else '-'
        lines.append(f"| {r['name']} | {r['class']} | {o['steady_ef']:.3f} | "
                     f"{b['steady_ef']:.3f} | {r['vs_baseline']:.2f}x | {bound} | {ratio} | "
                     f"{o['peak_force']:.1f} | {o['contact_lost']:.0f} |")
    lines.append('')
    for t in row['targets']:
        lines.append(f"- {'PASS' if t['passed'] else 'FAIL'} {t['target']} "
                     f"(worst {t['worst']:.2f}x)")
    return '\n'.join(lines)
