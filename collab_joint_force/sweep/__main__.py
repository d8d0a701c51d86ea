"""``python -m collab_joint_force.sweep [--quick | --random N [--seed S]] [--jobs N] [--out DIR]
[--cells TEXT ...]``.

Runs the force law over the envelope of :mod:`.grid` (236 cells: the 126 of the generalization
grid and the 110 of issue 23's rows; ``--quick``: 12; ``--random N --seed S``: N cells drawn
from the envelope, :mod:`.draw`, the seed stated in the report), ours and
the constant-impedance baseline on identical inputs and noise seeds, through the nodes' cores
and input rules without DDS (:mod:`.offline`), and writes ``DIR/sweep.json``, the heatmaps
(``heatmap_mean_abs_ef.png``, ``heatmap_overshoot.png``) and ``DIR/report.md``; the targets
and the worst cells are printed. The whole grid then runs the arm row (:mod:`.arm_row`, the
end-effector law on the simulated Panda, ``DIR/arm.json`` and a table in the report;
``--no-arm`` skips it). ``-p node.param:=value`` sets a node parameter on our
variant only (trying a tuning on the grid). Exit code 0 when every target holds, 1 when one
fails, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time
from typing import Any, Dict, List, Optional


def _parse_set(items: List[str]) -> Dict[str, Dict[str, Any]]:
    import yaml
    out: Dict[str, Dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition(':=')
        node, dot, param = key.partition('.')
        if not sep or not dot or not param:
            raise ValueError(f'-p {item!r}: expected node.param:=value, e.g. '
                             'impedance_controller.approach_speed:=0.02')
        out.setdefault(node, {})[param] = yaml.safe_load(value)
    return out


def _rescore(src: pathlib.Path, out: pathlib.Path, plots: bool) -> int:
    """``--rescore``: the results of a ``sweep.json`` judged and written again."""
    import json
    import math
    from collab_joint_force.sweep import report

    def num(x: Any) -> Any:
        return math.nan if x is None else x

    try:
        doc = json.loads(src.read_text())
    except (OSError, ValueError) as exc:
        print(f'error: --rescore {src}: {exc}', file=sys.stderr)
        return 2
    results = [{'cell': c['cell'], 'wall_s': c.get('wall_s', 0.0), 'info': c['info'],
                'metrics': {law: {k: num(v) for k, v in m.items()}
                            for law, m in c['metrics'].items()},
                'bound': {k: num(v) if k != 'window' else v
                          for k, v in (c.get('bound') or {}).items()},
                'twin': c.get('twin'), 'twin_ef': num(c.get('twin_ef'))}
               for c in doc['cells']]
    rnd = doc.get('random')
    new = report.write(out, results, doc['command'], doc.get('versions'), plots=plots,
                       random=(rnd['cells'], rnd['seed']) if rnd else None)
    print(new.pop('_terminal'))
    return 0 if all(t['passed'] for t in new['targets']) else 1


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m collab_joint_force.sweep',
                                 description='Sweep the force law over the envelope.')
    ap.add_argument('--quick', action='store_true', help='12 cells instead of the whole grid')
    ap.add_argument('--random', type=int, default=None, metavar='N',
                    help='N cells drawn from the envelope instead of the grid')
    ap.add_argument('--seed', type=int, default=0, help='seed of --random (default 0)')
    ap.add_argument('--jobs', type=int, default=None,
                    help='cells at once in worker processes (default 2 with >= 2 cores)')
    ap.add_argument('--out', default='out/sweep', help='output folder (default out/sweep)')
    ap.add_argument('--cells', nargs='+', metavar='TEXT',
                    help='only the cells whose name contains one of these')
    ap.add_argument('--no-plots', action='store_true', help='skip the heatmaps')
    ap.add_argument('--no-arm', action='store_true',
                    help='skip the arm row (the whole grid runs it; --quick, --random and '
                         '--cells do not)')
    ap.add_argument('--rescore', metavar='SWEEP_JSON',
                    help="judge a written sweep.json again (today's verdicts, no run) into "
                         '--out')
    ap.add_argument('-p', dest='set', action='append', default=[], metavar='NODE.P:=V',
                    help='a node parameter of our variant, e.g. '
                         'impedance_controller.approach_speed:=0.02')
    a = ap.parse_args(argv)
    if a.rescore:
        return _rescore(pathlib.Path(a.rescore), pathlib.Path(a.out), not a.no_plots)
    from collab_joint_force.scenarios.spec import ScenarioError
    from collab_joint_force.sweep import grid, report
    from collab_joint_force.sweep.run import run_cells
    try:
        ours = _parse_set(a.set)
        if a.random is not None:
            if a.random < 1 or a.quick:
                raise ValueError('--random N needs N >= 1 and no --quick')
            from collab_joint_force.sweep.draw import draw
            cells = draw(a.random, a.seed)
        else:
            cells = grid.quick_cells() if a.quick else grid.cells()
        if a.cells:
            cells = [c for c in cells if any(t in c.name for t in a.cells)]
            if not cells:
                raise ValueError(f'--cells {a.cells}: no cell name contains any of them')
        for c in cells[:1]:
            grid.scenario(c, ours)          # bad parameters: refused here, in one line
    except (ValueError, ScenarioError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    jobs = a.jobs if a.jobs else min(2, os.cpu_count() or 1)
    if jobs < 1:
        print('error: --jobs must be >= 1', file=sys.stderr)
        return 2
    out = pathlib.Path(a.out)
    tty = sys.stdout.isatty()
    print(f'{len(cells)} cells x 2 laws (and still twins of the moving ones), {jobs} at '
          f'once; output in {out}/', flush=True)

    def progress(done: int, total: int, elapsed: float) -> None:
        if tty or done == total or done % 10 == 0:
            eta = elapsed / done * (total - done)
            lead = '\r' if tty else ''
            print(f'{lead}cell {done}/{total}, {elapsed:.0f} s, about {eta:.0f} s left',
                  end='' if tty and done < total else '\n', flush=True)

    t0 = time.monotonic()
    try:
        results = run_cells(cells, jobs, progress, ours)
    except KeyboardInterrupt:
        print('\ninterrupted: nothing written', file=sys.stderr)
        return 130
    from collab_joint_force.scenarios.report import versions
    cmd = 'python -m collab_joint_force.sweep ' + ' '.join(sys.argv[1:] if argv is None
                                                           else argv)
    doc = report.write(out, results, cmd.strip(), versions(), plots=not a.no_plots,
                       random=None if a.random is None else (a.random, a.seed))
    print(doc.pop('_terminal'))
    passed = all(t['passed'] for t in doc['targets'])
    if not (a.no_arm or a.quick or a.random is not None or a.cells):
        passed &= _arm_row(out, progress)
    print(f'wrote {out}/sweep.json, report.md' + ('' if a.no_plots else ' and the figures')
          + f' ({time.monotonic() - t0:.0f} s)')
    return 0 if passed else 1


def _arm_row(out: pathlib.Path, progress: Any) -> bool:
    """The arm row (:mod:`.arm_row`): ``arm.json``, its table appended to ``report.md`` and
    printed; whether its targets pass."""
    from collab_joint_force.sweep import arm_row
    print('arm row: 6 cells x 2 laws on the simulated Panda', flush=True)
    t0 = time.monotonic()
    row = arm_row.run(lambda done, total: progress(done, total, time.monotonic() - t0))
    (out / 'arm.json').write_text(json.dumps(row, indent=1))
    text = arm_row.table(row)
    with open(out / 'report.md', 'a', encoding='utf-8') as f:
        f.write('\n\n' + text + '\n')
    print(text)
    return all(t['passed'] for t in row['targets'])


if __name__ == '__main__':
    sys.exit(main())
