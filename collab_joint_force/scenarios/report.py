"""The results of a demo run: terminal table, ``report.md``, ``metrics.json``.

A row per scenario and metric: the paper's claim where it states one, the baseline, ours, the
target (of the observer and controller issues, or the demo's own where they state none) and
PASS / FAIL. A target ``{max: a, min: b, vs_baseline: r}`` passes when ``ours <= a``,
``ours >= b`` and ``ours <= r * baseline`` (a baseline that never settles, ``inf``, is beaten by
any finite value); an undefined or never-reached value (null in JSON) fails. Nothing is
rounded away: the numbers are the scored values of the bags.

``metrics.json`` is the issue's contract: ``{"scenarios": {<scenario>: {<variant>: {<metric>:
number | null}}}, "targets": {<scenario>: {<metric>: {...}}}, "versions": {...}}``.
"""

from __future__ import annotations

import json
import math
import pathlib
import platform
import subprocess
import sys
from typing import Any, Dict, List, Optional, Tuple

from collab_joint_force.scenarios.score import clean, fmt
from collab_joint_force.scenarios.library import read_yaml
from collab_joint_force.scenarios.spec import FILES, Scenario

Results = Dict[str, Dict[str, Dict[str, Any]]]   # scenario -> variant -> {'metrics', 'run'}


def judge(target: Dict[str, float], ours: Optional[float],
          base: Optional[float]) -> Tuple[bool, str]:
    """(passed, why not) of one target (module docstring)."""
    if ours is None or math.isnan(ours):
        return False, 'undefined'
    if 'max' in target and not ours <= target['max']:
        return False, ''
    if 'min' in target and not ours >= target['min']:
        return False, ''
    if 'vs_baseline' in target:
        if base is None or math.isnan(base):
            return False, 'no baseline'
        if not (math.isinf(base) and math.isfinite(ours)) and not \
                ours <= target['vs_baseline'] * base:
            return False, f'> {target["vs_baseline"]:g} x baseline'
    return True, ''


def target_text(target: Optional[Dict[str, float]]) -> str:
    """'<= 0.07, <= 0.5 x base' for people."""
    if not target:
        return '-'
    parts = []
    if 'max' in target:
        parts.append(f'<= {target["max"]:g}')
    if 'min' in target:
        parts.append(f'>= {target["min"]:g}')
    if 'vs_baseline' in target:
        parts.append(f'<= {target["vs_baseline"]:g}x base')
    return ', '.join(parts)


def aggregates(results: Results) -> Dict[str, Dict[str, Any]]:
    """Rows over several scenarios (``files/_aggregates.yaml``): the mean of each metric of
    each variant over the member scenarios that ran (inf if any member is inf)."""
    path = FILES / '_aggregates.yaml'
    spec = read_yaml(path) if path.is_file() else {}
    out = {}
    for name, agg in (spec or {}).items():
        members = [m for m in agg['of'] if m in results]
        if not members:
            continue
        variants = sorted({v for m in members for v in results[m]})
        values: Dict[str, Dict[str, float]] = {}
        for v in variants:
            values[v] = {}
            for metric in agg['metrics']:
                xs = [results[m].get(v, {}).get('metrics', {}).get(metric) for m in members]
                xs = [math.nan if x is None else x for x in xs]
                values[v][metric] = float(sum(xs) / len(xs)) if xs else math.nan
        first = results[members[0]]
        roles = {v: first[v].get('role', '') for v in first}
        out[name] = {'title': agg.get('title', name), 'members': members,
                     'complete': len(members) == len(agg['of']), 'values': values,
                     'targets': agg.get('targets', {}), 'claims': agg.get('claims', {}),
                     'metrics': agg['metrics'], 'roles': roles}
    return out


def rows(scenarios: List[Scenario], results: Results,
         aggs: Dict[str, Dict[str, Any]]) -> List[Dict[str, Any]]:
    """One dict per table row (scenario, metric, paper, baseline, ours, target, ok, note)."""
    out = []
    for sc in scenarios:
        res = results.get(sc.name, {})
        errors = [f'{v}: {r["run"].error}' for v, r in res.items() if r['run'].error]
        for err in errors:
            out.append({'scenario': sc.name, 'metric': 'RUN ERROR', 'paper': '', 'baseline':
                        None, 'ours': None, 'target': '-', 'ok': None, 'note': err})
        ours = res.get(sc.ours, {}).get('metrics', {})
        base = res.get(sc.baseline, {}).get('metrics', {})
        for m in sc.metrics:
            out.append(_row(sc.name, m, sc.claims.get(m, ''), base.get(m), ours.get(m),
                            sc.targets.get(m)))
    for name, agg in aggs.items():
        roles = {r: v for v, r in agg['roles'].items()}
        ours = agg['values'].get(roles.get('ours', ''), {})
        base = agg['values'].get(roles.get('baseline', ''), {})
        for m in agg['metrics']:
            row = _row(name, m, agg['claims'].get(m, ''), base.get(m), ours.get(m),
                       agg['targets'].get(m))
            if not agg['complete']:
                row['note'] = f'over {len(agg["members"])} scenarios only'
            out.append(row)
    return out


def _row(scenario: str, metric: str, claim: str, base: Optional[float], ours: Optional[float],
         target: Optional[Dict[str, float]]) -> Dict[str, Any]:
    ok, note = judge(target, ours, base) if target else (None, '')
    return {'scenario': scenario, 'metric': metric, 'paper': claim, 'baseline': base,
            'ours': ours, 'target': target_text(target), 'ok': ok, 'note': note}


def _mark(ok: Optional[bool]) -> str:
    return '' if ok is None else ('PASS' if ok else 'FAIL')


def terminal_table(table: List[Dict[str, Any]], width_paper: int = 36) -> str:
    """The table for the terminal (paper claims shortened to ``width_paper``)."""
    head = (f'{"scenario":<20} {"metric":<16} {"baseline":>9} {"ours":>9} {"target":<22} '
            f'{"result":<6} paper')
    lines = [head, '-' * len(head)]
    for r in table:
        if r['metric'] == 'RUN ERROR':
            lines.append(f'{r["scenario"]:<20} RUN ERROR  {r["note"]}')
            continue
        paper = r['paper'] if len(r['paper']) <= width_paper else \
            r['paper'][:width_paper - 3] + '...'
        note = f' ({r["note"]})' if r['note'] else ''
        lines.append(f'{r["scenario"]:<20} {r["metric"]:<16} {fmt(r["baseline"]):>9} '
                     f'{fmt(r["ours"]):>9} {r["target"]:<22} {_mark(r["ok"]) + note:<6} '
                     f'{paper}')
    lines += ['-' * len(head), summary(table)]
    return '\n'.join(lines)


def inexact(results: Results) -> List[str]:
    """Runs disturbed by the machine: watchdog holds or lockstep timeouts (wall-clock
    stalls) mean the run did not follow simulated time alone and will not repeat exactly."""
    out = []
    for sc, res in results.items():
        for v, r in res.items():
            run = r['run']
            if run.mode == 'in-process' and (run.holds or run.lockstep_timeouts):
                out.append(f'{sc}__{v} ({run.holds} watchdog holds, {run.lockstep_timeouts} '
                           'lockstep timeouts)')
    return out


def summary(table: List[Dict[str, Any]]) -> str:
    """'41 of 60 targets met; 19 FAIL; 2 run errors'."""
    judged = [r for r in table if r['ok'] is not None]
    passed = sum(1 for r in judged if r['ok'])
    errors = sum(1 for r in table if r['metric'] == 'RUN ERROR')
    return (f'{passed} of {len(judged)} targets met'
            + ('' if passed == len(judged) else f'; {len(judged) - passed} FAIL')
            + (f'; {errors} run error(s): their targets cannot be judged' if errors else ''))


def markdown_table(table: List[Dict[str, Any]]) -> str:
    """The table as GitHub markdown."""
    lines = ['| scenario | metric | paper | baseline | ours | target | result |',
             '|---|---|---|---:|---:|---|---|']
    for r in table:
        if r['metric'] == 'RUN ERROR':
            lines.append(f'| {r["scenario"]} | **run error** | | | | | {r["note"]} |')
            continue
        note = f' ({r["note"]})' if r['note'] else ''
        mark = _mark(r['ok'])
        mark = f'**{mark}**' if mark == 'FAIL' else mark
        lines.append(f'| {r["scenario"]} | {r["metric"]} | {r["paper"]} | {fmt(r["baseline"])} '
                     f'| {fmt(r["ours"])} | {r["target"]} | {mark}{note} |')
    return '\n'.join(lines)


def versions() -> Dict[str, str]:
    """Versions of the package, the git commit, Python and the libraries that matter."""
    from importlib import metadata
    root = pathlib.Path(__file__).resolve().parents[2]
    out = {'collab_joint_force': _package_version(root), 'python': platform.python_version(),
           'platform': platform.platform(), 'ros_distro': 'jazzy'}
    try:
        commit = subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], cwd=root, text=True,
                                capture_output=True, timeout=5).stdout.strip()
        dirty = subprocess.run(['git', 'status', '--porcelain'], cwd=root, text=True,
                               capture_output=True, timeout=5).stdout.strip()
        if commit:
            out['git'] = commit + ('+dirty' if dirty else '')
    except (OSError, subprocess.SubprocessError):
        pass
    for dist in ('numpy', 'matplotlib', 'mcap', 'mcap-ros2-support', 'PyYAML',
                 'ros-jazzy-rclpy'):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    if 'ros-jazzy-rclpy' not in out:
        try:
            import rclpy  # noqa: F401
            out['rclpy'] = getattr(sys.modules['rclpy'], '__version__', 'installed')
        except ImportError:
            pass
    return out


def _package_version(root: pathlib.Path) -> str:
    import re
    try:
        text = (root / 'package.xml').read_text()
        m = re.search(r'<version>([^<]+)</version>', text)
        return m.group(1) if m else 'unknown'
    except OSError:
        return 'unknown'


def metrics_json(scenarios: List[Scenario], results: Results,
                 aggs: Dict[str, Dict[str, Any]], vers: Dict[str, str]) -> Dict[str, Any]:
    """The contract document (module docstring)."""
    doc: Dict[str, Any] = {'scenarios': {}, 'targets': {}, 'versions': vers}
    for sc in scenarios:
        res = results.get(sc.name, {})
        doc['scenarios'][sc.name] = {v: {m: clean(x) for m, x in r['metrics'].items()}
                                     for v, r in res.items() if not r['run'].error}
        if sc.targets:
            doc['targets'][sc.name] = sc.targets
    for name, agg in aggs.items():
        doc['scenarios'][name] = {v: {m: clean(x) for m, x in vals.items()}
                                  for v, vals in agg['values'].items()}
        if agg['targets']:
            doc['targets'][name] = agg['targets']
    return doc


def write(out: pathlib.Path, scenarios: List[Scenario], results: Results, command: str,
          plots: List[str], wall_s: float, mode: str) -> Tuple[str, List[Dict[str, Any]]]:
    """Write ``report.md`` and ``metrics.json`` into ``out``; return (terminal table, rows)."""
    aggs = aggregates(results)
    table = rows(scenarios, results, aggs)
    vers = versions()
    doc = metrics_json(scenarios, results, aggs, vers)
    (out / 'metrics.json').write_text(json.dumps(doc, indent=1, sort_keys=True) + '\n')
    md = ["# collab_joint_force: the paper's experiments in simulation", '',
          'Wang, Guan, Zhu, Xi, *Variable Impedance Force Tracking with a Collaborative Joint '
          'Based on Second-Order Momentum Observer Under Uncertain Environment* (ICIRA 2021), '
          'reproduced on the simulated joint, ours side by side with the baseline on '
          'identical inputs and seeds. Every number below is scored from the recorded bags '
          '(`bags/<scenario>__<variant>/`); re-score any of them with '
          '`python -m collab_joint_force.demo score <bag>`.', '',
          f'**{summary(table)}.**', '']
    if inexact(results):
        md += ['**Warning**: runs disturbed by wall-clock stalls (the machine was overloaded?): '
               + ', '.join(inexact(results)) + '. Their numbers are not exact repeats.', '']
    md += ['## Reproduce', '', '```bash', command, '```', '',
           f'Mode: {mode}. Wall time of the run: {wall_s:.1f} s.', '',
           '## Results', '',
           'ef = Fd - F against the true contact force of the simulation; forces in Nm, times '
           'in s, detection latencies in ms. "never" = not reached; "-" = undefined. Targets: '
           'the observer issue (paper_4_1), the controller issue (still, paper_4_2, paper_4_3, '
           "moving), the demo's own for collision_5_1 (the paper gives no figure).", '',
           markdown_table(table), '']
    if plots:
        md += ['## Plots', ''] + [f'![{p}]({p})' for p in plots] + ['']
    md += ['## Scenarios and parameters', '']
    for sc in scenarios:
        md += _scenario_md(sc, results.get(sc.name, {}))
    md += ['## Versions', ''] + [f'- {k}: {v}' for k, v in vers.items()] + ['']
    (out / 'report.md').write_text('\n'.join(md))
    text = terminal_table(table)
    bad = inexact(results)
    if bad:
        text += ('\nWARNING: runs disturbed by wall-clock stalls (an overloaded machine?), '
                 'not exact: ' + ', '.join(bad))
    return text, table


def _scenario_md(sc: Scenario, res: Dict[str, Dict[str, Any]]) -> List[str]:
    lines = [f'### {sc.name}', '', f'{sc.title} ({sc.section}); duration '
             f'{sc.duration:g} s, seed {sc.seed}; file `{pathlib.Path(sc.path).name}`.', '']
    for v in sc.variants:
        params = sc.node_params(v)
        lines.append(f'- **{v}** ({sc.role(v) or "variant"}):')
        for node, p in params.items():
            text = ', '.join(f'{k}={p[k]}' for k in sorted(p))
            lines.append(f'  - {node}: {text}')
        run = res.get(v, {}).get('run')
        if run is not None:
            here = run.mode == 'in-process'     # the counters live in the node objects
            info = (f'  - run: {run.mode}, {run.sim_s:.3f} s simulated in {run.wall_s:.1f} s, '
                    f'{run.steps} steps, watchdog holds {run.holds if here else "n/a"}, '
                    f'lockstep timeouts {run.lockstep_timeouts if here else "n/a"}')
            if run.changes:
                info += '; parameter changes: ' + '; '.join(
                    f'{c["node"]} {c["set"]} at {c["time"]:g} s '
                    f'{"ok" if c["ok"] else "REJECTED: " + c["reason"]}'
                    # a service call's answer is its result (the identification)
                    f'{": " + c["reason"] if c["ok"] and "call" in c["set"] else ""}'
                    for c in run.changes)
            if run.error:
                info += f'; **error: {run.error}**'
            lines.append(info)
    return lines + ['']
