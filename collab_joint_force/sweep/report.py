"""The sweep's outputs: ``sweep.json``, the heatmaps, ``report.md`` and the terminal table.

``sweep.json``: ``{'command', 'cells': [{cell, metrics: {law: {...}}, info, verdict}],
'targets': [{target, passed, detail, worst}], 'versions'}``. Heatmaps: one panel per desired
force and approach, rows the surface motions (and the stiffness ramp), columns the stiffness;
the colour is ours / baseline (log scale, green below 1), the number in each square the ratio.
``heatmap_ratio_to_bound.png`` (:mod:`.bound`, issue 23): every row of the grid (the issue-23
rows too), the colour ours' moving-part mean ``|ef|`` over the cell's bound, the letter its
class (f feasible, m marginal, i infeasible); a random draw has a scatter instead
(``scatter_ratio_to_bound.png``: the ratio against the contact-losing error over Fd).
"""

from __future__ import annotations

import json
import math
import pathlib
from typing import Any, Dict, List, Optional, Tuple

from collab_joint_force.sweep.grid import APPROACH, FORCES, MOTIONS
from collab_joint_force.scenarios.score import clean
from collab_joint_force.sweep.panels import panels
from collab_joint_force.sweep.verdict import bound_summary, judge_cell, targets

WORST = 12


def document(results: List[Dict[str, Any]], command: str,
             versions: Optional[Dict[str, str]] = None) -> Dict[str, Any]:
    """The ``sweep.json`` document (metrics as JSON numbers: nan and inf become null)."""
    cells = []
    for r in results:
        v = judge_cell(r)
        cells.append({'cell': r['cell'], 'wall_s': round(r['wall_s'], 3),
                      'metrics': {law: {k: clean(x) for k, x in m.items()}
                                  for law, m in r['metrics'].items()},
                      'info': {law: {k: (clean(x) if isinstance(x, float) else x)
                                     for k, x in i.items()} for law, i in r['info'].items()},
                      'bound': {k: (clean(x) if isinstance(x, float) else x)
                                for k, x in (r.get('bound') or {}).items()},
                      'twin': r.get('twin'), 'twin_ef': clean(r.get('twin_ef', math.nan)),
                      'verdict': {k: (clean(x) if isinstance(x, float) else x)
                                  for k, x in v.items()}})
    summary = bound_summary(results)
    summary['best_ratio_stable']['ratio'] = clean(summary['best_ratio_stable']['ratio'])
    return {'command': command, 'cells': cells, 'targets': targets(results),
            'bound_summary': summary, 'versions': versions or {}}


def worst_cells(results: List[Dict[str, Any]], n: int = WORST) -> List[Dict[str, Any]]:
    """The cells that fail a target, worst first (unstable, then by ratio), at most ``n``."""
    rows = []
    for r in results:
        v = judge_cell(r)
        fails = []
        if not v['stable']:
            fails.append('unstable: ' + v['why_unstable'])
        if v['ratio_ok'] is False:
            fails.append(f"worse than the baseline ({v['ratio']:.2f}x)")
        if v['onset_ok'] is False:
            fails.append(f"onset overshoot {v['onset_overshoot']:.3f} Nm")
        if v.get('collisions_ok') is False:
            fails.append(f"{v['false_collisions']:.0f} false collision(s)")
        if v.get('bound_ok') is False:
            fails.append(f"{v['bound_ratio']:.1f}x the bound")
        if v.get('hard_ok') is False:
            fails.append(f"{v['class']}: {v['why_hard']}")
        if not fails:
            continue
        m = r['metrics']
        rows.append({'cell': r['cell']['name'], 'ours': m['adaptive'].get('mean_abs_ef'),
                     'baseline': m['constant'].get('mean_abs_ef'), 'ratio': v['ratio'],
                     'stable': v['stable'], 'fails': '; '.join(fails)})
    rows.sort(key=lambda x: (x['stable'], -(x['ratio'] if math.isfinite(x['ratio']) else 1e9)))
    return rows[:n]


def _f(x: Any, spec: str = '.3f') -> str:
    return format(x, spec) if isinstance(x, (int, float)) and math.isfinite(x) else '-'


def terminal(doc: Dict[str, Any], worst: List[Dict[str, Any]]) -> str:
    """The targets and the worst cells, for people."""
    lines = ['targets (ours, every cell of the grid):']
    for t in doc['targets']:
        lines.append(f"  {'PASS' if t['passed'] else 'FAIL'}  {t['target']}: {t['detail']}"
                     + (f"  (worst: {t['worst']})" if t['worst'] else ''))
    lines.append('  target 5 (shipped demo scenarios keep their results): make demo')
    lines += summary_lines(doc['bound_summary'])
    if worst:
        lines.append(f'worst cells ({len(worst)} shown): mean |ef| ours / baseline [Nm]')
        w = max(len(r['cell']) for r in worst)
        for r in worst:
            lines.append(f"  {r['cell']:<{w}}  {_f(r['ours'])} / {_f(r['baseline'])}  "
                         f"{r['fails']}")
    else:
        lines.append('no cell fails a target')
    return '\n'.join(lines)


def markdown(doc: Dict[str, Any], worst: List[Dict[str, Any]], images: List[str]) -> str:
    rnd = doc.get('random')
    out = ['# Force-law sweep', '', f"`{doc['command']}`: {len(doc['cells'])} cells, ours "
           '(adaptive) and the constant-impedance baseline on identical inputs and seeds'
           + (f" (random draw, seed {rnd['seed']})" if rnd else '') + '.', '',
           '| target | verdict | detail | worst cell |', '|---|---|---|---|']
    for t in doc['targets']:
        out.append(f"| {t['target']} | {'PASS' if t['passed'] else 'FAIL'} | {t['detail']} | "
                   f"{t['worst'] or '-'} |")
    out += ['', 'Target 5 (the shipped demo scenarios keep their results) is judged by '
            '`make demo`, not here.', '']
    out += ['- ' + x.strip() for x in summary_lines(doc['bound_summary'])] + ['']
    for img in images:
        out += [f'![{img}]({img})', '']
    out += ['## Worst cells', '']
    if worst:
        out += ['| cell | ours mean abs(ef) | baseline | fails |', '|---|---|---|---|']
        out += [f"| {r['cell']} | {_f(r['ours'])} | {_f(r['baseline'])} | {r['fails']} |"
                for r in worst]
    else:
        out.append('No cell fails a target.')
    out += ['', '## Every cell', '',
            '| cell | ours mean abs(ef) | baseline | ratio | onset overshoot | false collisions '
            '(residual peak) | class | bound [Nm] | moving abs(ef) | ratio to bound | twin | '
            'k err | qe err [mm] | stable |',
            '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for c in doc['cells']:
        m, v = c['metrics'], c['verdict']
        out.append(f"| {c['cell']['name']} | {_f(m['adaptive'].get('mean_abs_ef'))} | "
                   f"{_f(m['constant'].get('mean_abs_ef'))} | {_f(v['ratio'], '.2f')} | "
                   f"{_f(m['adaptive'].get('onset_overshoot'))} | "
                   f"{_f(m['adaptive'].get('false_collisions'), '.0f')} "
                   f"({_f(m['adaptive'].get('collision_residual_peak'))}) | "
                   f"{v.get('class', '-')} | {_f(v.get('bound'), '.4f')} | "
                   f"{_f(v.get('moving_abs_ef'))} | {_f(v.get('bound_ratio'), '.2f')} | "
                   f"{_f(v.get('twin_ef'), '.4f')} | {_f(v.get('k_err'), '.2f')} | "
                   f"{_f(v.get('qe_err_mm'), '.2f')} | "
                   f"{'yes' if v['stable'] else 'no: ' + v['why_unstable']} |")
    return '\n'.join(out) + '\n'


def summary_lines(s: Dict[str, Any]) -> List[str]:
    """The bound summary (:func:`.verdict.bound_summary`) for people."""
    c, st, f = s['classes'], s['stable_per_class'], s['feasible_stable_ratio']
    lines = ['  cells per class (ours stable): ' + ', '.join(
        f'{k} {c[k]} ({st[k]})' for k in ('feasible', 'marginal', 'infeasible', 'still'))]
    if f.get('n'):
        lines.append(f"  ratio to the bound on the {f['n']} feasible stable moving cells: "
                     f"median {f['median']:.2f}, {f['min']:.2f}-{f['max']:.2f}")
    b = s['best_ratio_stable']
    if b['cell']:
        lines.append('  lowest ratio to the bound of any stable moving cell: '
                     f"{_f(b['ratio'], '.2f')} ({b['cell']})")
    return lines


def heatmap(results: List[Dict[str, Any]], metric: str, path: pathlib.Path) -> bool:
    """Ours / baseline of ``metric`` per cell as a grid of panels; False without matplotlib."""
    try:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        from matplotlib.colors import LogNorm
    except ImportError:
        return False
    rows = [m for m in MOTIONS]

    def value(r: Dict[str, Any]) -> Optional[Tuple[float, str]]:
        o = r['metrics']['adaptive'].get(metric)
        c = r['metrics']['constant'].get(metric)
        if o is None or c is None or not (math.isfinite(o) and math.isfinite(c)):
            return None
        ratio = max(o, 1e-6) / max(c, 1e-6)
        return ratio, f'{ratio:.2f}' + ('' if judge_cell(r)['stable'] else '*')
    fig, axes, im = panels(plt, results, rows, FORCES, value, LogNorm(vmin=0.05, vmax=20.0),
                           (4.4 * len(FORCES) + 1.6, 2.8 * len(APPROACH) + 0.8), 7,
                           [m if m != 'ramp' else 'ramp 3k-30k' for m in rows])
    fig.suptitle(f'{metric}: ours / baseline (green < 1; * = ours unstable)', fontsize=10)
    if im is not None:
        fig.colorbar(im, ax=axes, shrink=0.8, label='ours / baseline')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def write(out: pathlib.Path, results: List[Dict[str, Any]], command: str,
          versions: Optional[Dict[str, str]] = None,
          plots: bool = True, random: Optional[tuple] = None) -> Dict[str, Any]:
    """Write everything into ``out``; returns the document; ``random``: (cells, seed) of a
    random draw, stated in the document and the report."""
    out.mkdir(parents=True, exist_ok=True)
    doc = document(results, command, versions)
    images = []
    if random is not None:
        doc['random'] = {'cells': random[0], 'seed': random[1]}
    (out / 'sweep.json').write_text(json.dumps(doc, indent=1, sort_keys=True) + '\n')
    grid = any(r['cell'].get('kind', 'grid') == 'grid' for r in results)
    if plots:
        for metric, name in (('mean_abs_ef', 'heatmap_mean_abs_ef.png'),
                             ('overshoot', 'heatmap_overshoot.png')) if grid else ():
            if heatmap(results, metric, out / name):
                images.append(name)
        from collab_joint_force.sweep import plot_bound
        if plot_bound.heatmap(results, out / 'heatmap_ratio_to_bound.png'):
            images.append('heatmap_ratio_to_bound.png')
        if any(r['cell'].get('kind') == 'random' for r in results) and \
                plot_bound.scatter(results, out / 'scatter_ratio_to_bound.png'):
            images.append('scatter_ratio_to_bound.png')
    worst = worst_cells(results)
    (out / 'report.md').write_text(markdown(doc, worst, images))
    doc['_terminal'] = terminal(doc, worst)
    return doc
