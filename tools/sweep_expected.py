"""Write test/sweep_quick_expected.json from a quick sweep's sweep.json.

    python -m collab_joint_force.sweep --quick --out out/sweep_quick
    python tools/sweep_expected.py out/sweep_quick/sweep.json

The file holds, per quick cell, the verdicts the law had when it was accepted;
test/test_sweep.py fails when one that held fails (a regression), so rewrite it only after a
change of the law that the full sweep shows to be better.
"""

import json
import pathlib
import sys

OUT = pathlib.Path(__file__).resolve().parents[1] / 'test' / 'sweep_quick_expected.json'


def main(path: str) -> None:
    doc = json.loads(pathlib.Path(path).read_text())
    cells = {}
    for c in doc['cells']:
        v = c['verdict']
        cells[c['cell']['name']] = {
            'stable': v['stable'], 'ratio_ok': v['ratio_ok'], 'onset_ok': v['onset_ok'],
            'half': v['ratio'] is not None and v['ratio'] <= 0.5}
    OUT.write_text(json.dumps({'_what': __doc__.strip().splitlines()[0] + ' (see '
                               'tools/sweep_expected.py)', 'cells': cells},
                              indent=1, sort_keys=True) + '\n')
    print(f'wrote {OUT} ({len(cells)} cells)')


if __name__ == '__main__':
    main(sys.argv[1])
