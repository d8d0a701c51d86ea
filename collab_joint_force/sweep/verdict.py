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
   leaving ``collision_threshold``);
5. the shipped demo scenarios keep their results: judged by ``make demo`` against the
   previous ``metrics.json`` (:func:`demo_regressions`), not by the sweep.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Tuple

from collab_joint_force.sweep.grid import Cell, force_max as fd_max

RATIO_ALL = 1.0
RATIO_MOST = 0.5
MOST_SHARE = 0.8
ONSET_K_MAX = 30000.0


def _v(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) else math.nan


def stable(metrics: Dict[str, Any], info: Dict[str, Any], force: str) -> Tuple[bool, str]:
    """(stable, why not) for one law's metrics on a cell (module docstring)."""
    f = fd_max(force)
    why = []
    peak = _v(metrics.get('peak_force'))
    if not peak <= f + max(2.0, f):
        why.append(f'peak force {peak:.2f} Nm > {f + max(2.0, f):.2f}')
    rip = _v(metrics.get('ripple_rms'))
    if not rip <= 0.05 + 0.02 * f:
        why.append(f'ripple {rip:.3f} Nm > {0.05 + 0.02 * f:.3f}')
    lost = _v(metrics.get('contact_lost'))
    if not lost == 0.0:
        why.append(f'contact lost {lost:.0f}x')
    if info.get('gave_up'):
        why.append('gave up (ef_max)')
    return not why, '; '.join(why)


def onset_limit(force: str) -> float:
    return max(0.25, 0.1 * fd_max(force))


def judge_cell(result: Dict[str, Any]) -> Dict[str, Any]:
    """The verdicts of one cell's result (:func:`.run.run_cell`)."""
    c = Cell(**{k: result['cell'][k] for k in ('motion', 'stiffness', 'force', 'approach')})
    ours, base = result['metrics']['adaptive'], result['metrics']['constant']
    s_ours, why_ours = stable(ours, result['info']['adaptive'], c.force)
    s_base, why_base = stable(base, result['info']['constant'], c.force)
    a, b = _v(ours.get('mean_abs_ef')), _v(base.get('mean_abs_ef'))
    ratio = a / b if b > 0 else math.inf
    onset_applies = c.k_max <= ONSET_K_MAX and c.approach == '1x'
    ons = _v(ours.get('onset_overshoot'))
    fc = _v(ours.get('false_collisions'))
    return {'stable': s_ours, 'why_unstable': why_ours, 'baseline_stable': s_base,
            'false_collisions': fc, 'collisions_ok': None if math.isnan(fc) else fc == 0.0,
            'baseline_why_unstable': why_base, 'ratio': ratio,
            'ratio_ok': (ratio <= RATIO_ALL) if s_base else None,
            'onset_applies': onset_applies, 'onset_overshoot': ons,
            'onset_ok': (ons <= onset_limit(c.force)) if onset_applies else None}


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
    return rows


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
