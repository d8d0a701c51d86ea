"""The ratio-to-bound figures (issue 23; :mod:`.bound`): a heatmap of the grid, a scatter of a
random draw. Ours' moving-part mean ``|ef|`` over the cell's bound, log colour (green at 1-2:
within the target, red far above), the letter the cell's class (f feasible, m marginal,
i infeasible), ``*`` ours unstable; still cells (no bound) are left blank.
"""

from __future__ import annotations

import math
import pathlib
from typing import Any, Dict, List, Tuple

from collab_joint_force.sweep.panels import panels
from collab_joint_force.sweep.verdict import judge_cell

LETTER = {'feasible': 'f', 'marginal': 'm', 'infeasible': 'i'}


def _plt() -> Any:
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        return plt
    except ImportError:
        return None


def heatmap(results: List[Dict[str, Any]], path: pathlib.Path) -> bool:
    """Grid cells' ratio to the bound, one panel per desired force and approach, rows the
    surface rows that move, columns the stiffness; False without matplotlib or grid cells."""
    from collab_joint_force.sweep.grid import ALL_FORCES, APPROACH
    plt = _plt()
    grid = [r for r in results if r['cell'].get('kind', 'grid') == 'grid']
    if plt is None or not grid:
        return False
    from matplotlib.colors import LogNorm
    rows = list(dict.fromkeys(r['cell']['motion'] for r in grid
                              if r['cell']['motion'] != 'still'))
    forces = [f for f in ALL_FORCES if any(r['cell']['force'] == f for r in grid)]

    def value(r: Dict[str, Any]) -> Tuple[float, str]:
        v = judge_cell(r)
        ratio = v['bound_ratio']
        text = (f'{ratio:.1f}' if math.isfinite(ratio) else '-') + LETTER.get(v['class'], '') \
            + ('' if v['stable'] else '*')
        return (ratio if math.isfinite(ratio) else math.nan), text
    fig, axes, im = panels(plt, grid, rows, forces, value, LogNorm(vmin=0.5, vmax=50.0),
                           (3.6 * len(forces) + 1.6, 0.42 * len(rows) * len(APPROACH) + 1.6),
                           6)
    fig.suptitle('moving-part mean |ef| / physical bound (f/m/i: class; * = ours unstable; '
                 'ramp row: first column)', fontsize=9)
    if im is not None:
        fig.colorbar(im, ax=axes, shrink=0.8, label='ours / bound')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def scatter(results: List[Dict[str, Any]], path: pathlib.Path) -> bool:
    """Every moving cell: ratio to the bound against the contact-losing error over Fd."""
    plt = _plt()
    if plt is None:
        return False
    fig, ax = plt.subplots(figsize=(7.0, 4.6), layout='constrained')
    for cls, colour in (('feasible', 'tab:green'), ('marginal', 'tab:orange'),
                        ('infeasible', 'tab:red')):
        for ok, marker in ((True, 'o'), (False, 'x')):
            pts = [(max(r['bound']['loss_ratio'], 1e-4), judge_cell(r)['bound_ratio'])
                   for r in results if r.get('bound', {}).get('class') == cls
                   and r['bound'].get('window') is not None
                   and judge_cell(r)['stable'] is ok]
            pts = [p for p in pts if math.isfinite(p[1]) and p[1] > 0]
            if pts:
                ax.scatter(*zip(*pts), c=colour, marker=marker, s=14,
                           label=f"{cls}, {'stable' if ok else 'unstable'} ({len(pts)})")
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.axhline(2.0, color='k', lw=0.6, ls='--')
    ax.axvline(0.5, color='grey', lw=0.6)
    ax.axvline(1.0, color='grey', lw=0.6)
    ax.set_xlabel('contact-losing error of a perfect law / Fd (class: < 0.5, < 1, beyond)')
    ax.set_ylabel('ours moving-part mean |ef| / bound')
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
