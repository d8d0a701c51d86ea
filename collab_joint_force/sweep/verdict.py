"""The sweep's five targets, judged on the cells' metrics (pure Python, no ROS).

Per cell and law, from the metrics of :mod:`.grid`:

* **stable**: the contact force stays bounded (``peak_force <= fd_max + max(2 Nm, fd_max)``),
  no sustained limit cycle (``ripple_rms <= 0.05 Nm + 0.02 fd_max``), no contact loss after
  the first contact (``contact_lost == 0``) and the law did not give up (``ef_max``);
* **ratio**: ours' mean ``|ef|`` in contact over the baseline's.

Targets (ours, every cell; the law does not know which cell it is in):

1. ``stable`` on every cell;
2. ``ratio <= 1`` on every cell where the baseline is stable, and ``ratio <= 0.5`` on at
   least 80 % of all cells;
3. ``onset_overshoot <= max(0.25 Nm, 0.1 Fd)`` (``Fd`` the cell's largest desired force) on
   every cell whose surface is at most 30000 N/m, at the still_* approach speed (``1x``);
4. ``false_collisions == 0`` on every cell (issue 16: no cell intends a collision; a
   collision flag there is the observer's residual against the controller's expectation
   leaving ``collision_threshold``), except within ``grid.STEP_IMPACT`` of the kx3 row's
   stiffness step: a load step of 2 F in one cycle, to the observer a push of that size;
5. the shipped demo scenarios keep their results: judged by ``make demo`` against the
   previous ``metrics.json`` (:func:`demo_regressions`), not by the sweep.

Against the physical bound (issue 23, :mod:`.bound`; the cell's ``bound``, ``class``):

6. every *feasible* moving cell stable and its moving-part mean ``|ef|`` <= ``2 bound`` plus
   the still twin's mean ``|ef|`` over the same window (its onset and noise);
7. every *marginal or infeasible* cell: the force never above the controller's
   ``force_max``, no give-up that leaves the joint pressing (final force above Fd), and a
   diagnostic within 1 s of the motion (the law's ``environment.beyond``, published in
   ``~/environment``: :func:`collab_joint_force.core.law.environment.beyond`; FAIL where the
   law has none or it comes late);
8. ours' mean ``|ef|`` <= the baseline's + 0.005 Nm where the baseline is stable (target 2
   with the issue's margin);
9. the stiffness estimate within +-30 % of the truth on every stable cell, 1 s after the first
   contact (and after a stiffness step);
10. the surface position within 0.5 mm at the link end, the same cells and window (FAIL,
    "not estimated", where the law has no surface estimate).

A stiffness step up (the ``kx3`` rows) lifts the force by ``(x3 - 1) Fd`` before any law can
see it: ``stable`` allows that much more peak there (``peak_allow`` of the cell).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Tuple

from collab_joint_force.sweep.grid import force_max as _grid_fd_max

RATIO_ALL = 1.0
MARGIN = 0.005        # Nm: target 8, ours <= baseline + this
BOUND_X = 2.0         # target 6: moving-part error <= this x the bound (+ the twin's)
DIAG_S = 1.0          # target 7: the diagnostic within this [s]
K_REL = 0.3           # target 9
QE_MM = 0.5           # target 10 [mm at the link end]
RATIO_MOST = 0.5
MOST_SHARE = 0.8
ONSET_K_MAX = 30000.0


def _v(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) else math.nan


def stable(metrics: Dict[str, Any], info: Dict[str, Any], force: Any,
           peak_allow: float = 0.0) -> Tuple[bool, str]:
    """(stable, why not) for one law's metrics on a cell (module docstring); ``force`` a grid
    force name or the cell's largest desired force [Nm]."""
    f = _grid_fd_max(force) if isinstance(force, str) else float(force)
    why = []
    peak = _v(metrics.get('peak_force'))
    lim = f + max(2.0, f) + peak_allow
    if not peak <= lim:
        why.append(f'peak force {peak:.2f} Nm > {lim:.2f}')
    rip = _v(metrics.get('ripple_rms'))
    if not rip <= 0.05 + 0.02 * f:
        why.append(f'ripple {rip:.3f} Nm > {0.05 + 0.02 * f:.3f}')
    lost = _v(metrics.get('contact_lost'))
    if not lost == 0.0:
        why.append(f'contact lost {lost:.0f}x')
    if info.get('gave_up'):
        why.append('gave up (ef_max)')
    return not why, '; '.join(why)


def onset_limit(force: Any) -> float:
    return max(0.25, 0.1 * (_grid_fd_max(force) if isinstance(force, str) else float(force)))


def _cell_facts(cell: Dict[str, Any]) -> Dict[str, Any]:
    """fd_max, k_max, approach_x, onset window of a cell dict (older dicts: from the grid)."""
    if 'fd_max' in cell:
        return cell
    from collab_joint_force.sweep.grid import Cell
    return Cell(**{k: cell[k] for k in ('motion', 'stiffness', 'force', 'approach')}).as_dict()


def judge_cell(result: Dict[str, Any]) -> Dict[str, Any]:
    """The verdicts of one cell's result (:func:`.run.run_cell`)."""
    c = _cell_facts(result['cell'])
    ours, base = result['metrics']['adaptive'], result['metrics']['constant']
    allow = float(c.get('peak_allow', 0.0))
    s_ours, why_ours = stable(ours, result['info']['adaptive'], c['fd_max'], allow)
    s_base, why_base = stable(base, result['info']['constant'], c['fd_max'], allow)
    a, b = _v(ours.get('mean_abs_ef')), _v(base.get('mean_abs_ef'))
    ratio = a / b if b > 0 else math.inf
    onset_applies = (c['k_max'] <= ONSET_K_MAX and c['approach_x'] == 1.0
                     and c.get('onset_window', True))
    ons = _v(ours.get('onset_overshoot'))
    fc = _v(ours.get('false_collisions'))
    out = {'stable': s_ours, 'why_unstable': why_ours, 'baseline_stable': s_base,
           'false_collisions': fc, 'collisions_ok': None if math.isnan(fc) else fc == 0.0,
           'baseline_why_unstable': why_base, 'ratio': ratio,
           'ratio_ok': (ratio <= RATIO_ALL) if s_base else None,
           'margin_ok': (a <= b + MARGIN) if s_base else None,
           'onset_applies': onset_applies, 'onset_overshoot': ons,
           'onset_ok': (ons <= onset_limit(c['fd_max'])) if onset_applies else None}
    out.update(_bound_verdicts(result, s_ours))
    return out


def _bound_verdicts(result: Dict[str, Any], s_ours: bool) -> Dict[str, Any]:
    """Targets 6, 7, 9, 10 of one cell (module docstring)."""
    bd = result.get('bound') or {}
    ours, info = result['metrics']['adaptive'], result['info']['adaptive']
    moving = bd.get('window') is not None
    cls = bd.get('class') if moving else 'still'
    err, b, twin = (_v(ours.get('moving_abs_ef')), _v(bd.get('bound')),
                    _v(result.get('twin_ef')))
    allow = BOUND_X * b + (twin if math.isfinite(twin) else 0.0)
    out: Dict[str, Any] = {
        'class': cls, 'bound': b if moving else math.nan, 'moving_abs_ef': err,
        'twin_ef': twin, 'bound_ratio': err / b if moving and b > 0 else math.nan,
        'bound_ok': (s_ours and err <= allow) if cls == 'feasible' else None,
        'bound_allow': allow if cls == 'feasible' else math.nan}
    if cls in ('marginal', 'infeasible'):
        above = _v(ours.get('above_force_max_s'))
        diag = _v(info.get('diag_s'))
        why = []
        if not above == 0.0:
            why.append(f'{above:.3f} s above force_max')
        if info.get('pressing'):
            why.append('gave up pressing')
        if not diag <= DIAG_S:
            # nan: the law has no such field, inf: it never said so; one text for both (the
            # written sweep.json has null for either, and a rescore must judge the same)
            why.append(f'diagnostic {diag:.2f} s late' if math.isfinite(diag)
                       else 'no diagnostic')
        out.update(hard_ok=not why, why_hard='; '.join(why))
    else:
        out.update(hard_ok=None, why_hard='')
    k_err, qe_err = _v(ours.get('k_rel_err_max')), _v(ours.get('qe_err_mm_max'))
    out.update(k_err=k_err, qe_err_mm=qe_err,
               k_ok=(k_err <= K_REL) if s_ours else None,
               qe_ok=(qe_err <= QE_MM) if s_ours else None)
    return out


def targets(results: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """One row per target: ``{target, passed, detail, worst}`` (worst: a cell name)."""
    v = [(r['cell']['name'], judge_cell(r)) for r in results]
    rows = []
    bad = [(n, j) for n, j in v if not j['stable']]
    rows.append({'target': 'stable on every cell', 'passed': not bad,
                 'detail': f'{len(v) - len(bad)} of {len(v)} cells stable',
                 'worst': bad[0][0] + ': ' + bad[0][1]['why_unstable'] if bad else ''})
    cmp_ = [(n, j) for n, j in v if j['ratio_ok'] is not None]
    worse = sorted([(n, j) for n, j in cmp_ if not j['ratio_ok']], key=lambda x: -x[1]['ratio'])
    rows.append({'target': 'mean |ef| <= baseline where the baseline is stable',
                 'passed': not worse,
                 'detail': f'{len(cmp_) - len(worse)} of {len(cmp_)} cells',
                 'worst': f"{worse[0][0]}: {worse[0][1]['ratio']:.2f}x" if worse else ''})
    half = [j['ratio'] <= RATIO_MOST for _, j in v]
    share = sum(half) / len(half) if half else 0.0
    worst_ratio: Optional[Tuple[str, Dict[str, Any]]] = max(
        v, key=lambda x: x[1]['ratio']) if v else None
    rows.append({'target': f'mean |ef| <= {RATIO_MOST}x baseline on >= {MOST_SHARE:.0%} '
                           'of cells', 'passed': share >= MOST_SHARE,
                 'detail': f'{sum(half)} of {len(half)} cells ({share:.0%})',
                 'worst': (f"{worst_ratio[0]}: {worst_ratio[1]['ratio']:.2f}x"
                           if worst_ratio else '')})
    ons = [(n, j) for n, j in v if j['onset_applies']]
    over = sorted([(n, j) for n, j in ons if not j['onset_ok']],
                  key=lambda x: -x[1]['onset_overshoot'])
    rows.append({'target': 'onset overshoot <= max(0.25 Nm, 0.1 Fd), K <= 30000 N/m, 1x',
                 'passed': not over, 'detail': f'{len(ons) - len(over)} of {len(ons)} cells',
                 'worst': (f"{over[0][0]}: {over[0][1]['onset_overshoot']:.3f} Nm"
                           if over else '')})
    hit = sorted([(n, j) for n, j in v if j['collisions_ok'] is False],
                 key=lambda x: -_v(x[1]['false_collisions']))
    rows.append({'target': 'no false collision on any cell', 'passed': not hit,
                 'detail': f'{len(v) - len(hit)} of {len(v)} cells without one',
                 'worst': (f"{hit[0][0]}: {hit[0][1]['false_collisions']:.0f}" + (
                     f"; also {', '.join(n for n, _ in hit[1:4])}"
                     + (f' and {len(hit) - 4} more' if len(hit) > 4 else '')
                     if len(hit) > 1 else '') if hit else '')})
    return rows + bound_targets(v)


def _names(bad: List[Tuple[str, Dict[str, Any]]], fmt: Any, n: int = 3) -> str:
    """The first ``n`` failing cells as ``name: fmt(verdict)``, and how many more."""
    out = '; '.join(f'{name}: {fmt(j)}' for name, j in bad[:n])
    return out + (f' (and {len(bad) - n} more)' if len(bad) > n else '')


def _key(x: float) -> float:
    return -x if math.isfinite(x) else -1e18


def bound_targets(v: List[Tuple[str, Dict[str, Any]]]) -> List[Dict[str, Any]]:
    """Targets 6-10 (module docstring) over the cells' verdicts, worst cells first."""
    rows = []
    feas = [(n, j) for n, j in v if j['bound_ok'] is not None]
    bad = sorted([(n, j) for n, j in feas if not j['bound_ok']],
                 key=lambda x: (x[1]['stable'], _key(x[1]['bound_ratio'])))
    rows.append({'target': f'feasible cells: stable, moving-part mean |ef| <= {BOUND_X:g}x the '
                           'bound + the still twin', 'passed': bool(feas) and not bad,
                 'detail': f'{len(feas) - len(bad)} of {len(feas)} feasible cells',
                 'worst': _names(bad, lambda j: (
                     f"{j['moving_abs_ef']:.3f} Nm vs {j['bound_allow']:.3f} "
                     f"({j['bound_ratio']:.1f}x the bound)"
                     + ('' if j['stable'] else ', unstable: ' + j['why_unstable'])))})
    hard = [(n, j) for n, j in v if j['hard_ok'] is not None]
    bad = [(n, j) for n, j in hard if not j['hard_ok']]
    rows.append({'target': 'marginal/infeasible cells: force <= force_max, no give-up pressing, '
                           f'a diagnostic within {DIAG_S:g} s', 'passed': not bad,
                 'detail': f'{len(hard) - len(bad)} of {len(hard)} cells',
                 'worst': _names(bad, lambda j: j['why_hard'])})
    cmp_ = [(n, j) for n, j in v if j['margin_ok'] is not None]
    bad = sorted([(n, j) for n, j in cmp_ if not j['margin_ok']], key=lambda x: -x[1]['ratio'])
    rows.append({'target': f'mean |ef| <= baseline + {MARGIN:g} Nm where the baseline is stable',
                 'passed': not bad, 'detail': f'{len(cmp_) - len(bad)} of {len(cmp_)} cells',
                 'worst': _names(bad, lambda j: f"{j['ratio']:.2f}x")})
    for key, what, lim, unit in (('k_ok', 'stiffness estimate within +-30 %', 'k_err', ''),
                                 ('qe_ok', 'surface position within 0.5 mm', 'qe_err_mm',
                                  ' mm')):
        cells = [(n, j) for n, j in v if j[key] is not None]
        bad = sorted([(n, j) for n, j in cells if not j[key]], key=lambda x: _key(x[1][lim]))
        rows.append({'target': f'{what} on every stable cell (1 s after contact)',
                     'passed': bool(cells) and not bad,
                     'detail': f'{len(cells) - len(bad)} of {len(cells)} stable cells',
                     'worst': _names(bad, lambda j, lim=lim, unit=unit: (
                         ('not estimated' if lim == 'qe_err_mm' else 'no estimate in the window')
                         if math.isnan(j[lim]) else f'{j[lim]:.3g}{unit}'))})
    return rows


def bound_summary(results: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Counts per class and the ratio to the bound: median and range on the feasible stable
    moving cells, and the best (lowest) over every stable moving cell (a bound far above
    what the law reaches somewhere would be wrong)."""
    import numpy as np
    v = [(r['cell']['name'], judge_cell(r)) for r in results]
    counts = {c: sum(1 for _, j in v if j['class'] == c)
              for c in ('feasible', 'marginal', 'infeasible', 'still')}
    stable_cls = {c: sum(1 for _, j in v if j['class'] == c and j['stable']) for c in counts}
    fs = [j['bound_ratio'] for _, j in v if j['class'] == 'feasible' and j['stable']
          and math.isfinite(j['bound_ratio'])]
    st = [(j['bound_ratio'], n) for n, j in v if j['stable'] and math.isfinite(j['bound_ratio'])]
    best = min(st) if st else (math.nan, '')
    return {'classes': counts, 'stable_per_class': stable_cls,
            'feasible_stable_ratio': ({'n': len(fs), 'median': float(np.median(fs)),
                                       'min': float(min(fs)), 'max': float(max(fs))}
                                      if fs else {'n': 0}),
            'best_ratio_stable': {'ratio': best[0], 'cell': best[1]}}


def _roles(variants: Dict[str, Any]) -> Tuple[str, str]:
    ours = 'adaptive' if 'adaptive' in variants else 'somo'
    return ours, ('constant' if 'constant' in variants else 'fomo')


def demo_regressions(before: Dict[str, Any], after: Dict[str, Any],
                     rel: float = 0.10) -> List[str]:
    """Target 5: what got worse between two demo ``metrics.json`` documents (every metric of
    the package is better lower). A target that passed before and fails now, or a metric of
    ours more than ``rel`` (and 1e-3) worse, is listed."""
    from collab_joint_force.scenarios.report import judge
    out = []
    for name, sc in before.get('scenarios', {}).items():
        now = after.get('scenarios', {}).get(name)
        if now is None:
            out.append(f'{name}: missing from the new run')
            continue
        o, b = _roles(sc)
        for metric, tgt in before.get('targets', {}).get(name, {}).items():
            was = judge(tgt, _v(sc.get(o, {}).get(metric)), _v(sc.get(b, {}).get(metric)))[0]
            is_ = judge(tgt, _v(now.get(o, {}).get(metric)), _v(now.get(b, {}).get(metric)))[0]
            if was and not is_:
                out.append(f'{name}.{metric}: target passed before, fails now')
        for metric, vb in (sc.get(o) or {}).items():
            va = (now.get(o) or {}).get(metric)
            if vb is None and va is None:
                continue
            if vb is not None and va is None:
                out.append(f'{name}.{metric}: {vb:.4g} -> undefined/never')
            elif vb is not None and va - vb > max(rel * abs(vb), 1e-3):
                out.append(f'{name}.{metric}: {vb:.4g} -> {va:.4g}')
    return out
