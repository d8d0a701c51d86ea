"""The sweep's heatmaps share one layout: a panel per desired force (columns) and approach
(rows of panels), in each the surface rows against the stiffness columns, a value and a label
per cell, a log colour scale. :func:`panels` draws it; :mod:`.report` (ours / baseline) and
:mod:`.plot_bound` (ours / bound) say what a cell's value and label are.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

#: a cell's (value for the colour, NaN: blank; the text written on it), or None: nothing
CellValue = Callable[[Dict[str, Any]], Optional[Tuple[float, str]]]


def panels(plt: Any, results: List[Dict[str, Any]], rows: Sequence[str],
           forces: Sequence[Any], value: CellValue, norm: Any, figsize: Tuple[float, float],
           fontsize: float, row_labels: Optional[Sequence[str]] = None) -> Tuple[Any, Any, Any]:
    """``(fig, axes, image)`` of the grid ``results`` (their ``cell``'s motion, stiffness,
    force and approach; the ``ramp`` row has one cell, in the first column)."""
    import numpy as np
    from collab_joint_force.sweep.grid import APPROACH, STIFFNESS
    by = {(r['cell']['motion'], r['cell']['stiffness'], r['cell']['force'],
           r['cell']['approach']): r for r in results}
    fig, axes = plt.subplots(len(APPROACH), len(forces), figsize=figsize, squeeze=False,
                             layout='constrained')
    im = None
    for i, app in enumerate(APPROACH):
        for j, force in enumerate(forces):
            ax = axes[i][j]
            z = np.full((len(rows), len(STIFFNESS)), np.nan)
            for a, motion in enumerate(rows):
                for b, k in enumerate(STIFFNESS):
                    r = by.get((motion, None if motion == 'ramp' else k, force, app))
                    if r is None or (motion == 'ramp' and b != 0):
                        continue
                    got = value(r)
                    if got is None:
                        continue
                    z[a, b] = got[0]
                    ax.text(b, a, got[1], ha='center', va='center', fontsize=fontsize)
            im = ax.imshow(z, cmap='RdYlGn_r', norm=norm, aspect='auto')
            ax.set_xticks(range(len(STIFFNESS)), [f'{int(k)}' for k in STIFFNESS],
                          fontsize=fontsize)
            ax.set_yticks(range(len(rows)), (row_labels or rows) if j == 0 else [],
                          fontsize=fontsize)
            ax.set_title(f'{force}, approach {app}', fontsize=fontsize + 2)
            if i == len(APPROACH) - 1 and row_labels is not None:
                ax.set_xlabel('stiffness [N/m] (ramp row: first column)', fontsize=fontsize)
    return fig, axes, im
