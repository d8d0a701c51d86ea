"""Fuzz the safety invariants (issue 24, docs/safety.md) with fresh seeds for as long as asked.

    make fuzz ARGS='--minutes 30'        # or: python tools/fuzz_safety.py --minutes 30 --seed N

Draws whole scenarios (test/safety_harness.py: ``scenarios``), runs each through the nodes'
cores without DDS and checks every invariant at every cycle, in chunks of ``--chunk``
examples with seeds ``seed, seed + 1, ...`` (the first printed at the start), until the time is
up.  A violation is shrunk by Hypothesis to a minimal scenario, printed as a ``Case(...)``
literal (add it to ``REGRESSIONS`` in test/test_safety_properties.py) with the seed of its
chunk; exit 1.  Exit 0: no violation found.
"""

from __future__ import annotations

import argparse
import pathlib
import random
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'test'))


def main(argv: list | None = None) -> int:
    ap = argparse.ArgumentParser(prog='tools/fuzz_safety.py', description=__doc__.split('\n')[0])
    ap.add_argument('--minutes', type=float, default=5.0, help='how long to run (default 5)')
    ap.add_argument('--seed', type=int, default=None, help='first seed (default: fresh)')
    ap.add_argument('--chunk', type=int, default=20, help='examples per seed (default 20)')
    a = ap.parse_args(argv)
    from hypothesis import given, HealthCheck, seed, settings, strategies as st
    from safety_harness import check, run, scenarios

    first = a.seed if a.seed is not None else random.SystemRandom().randrange(2 ** 32)
    print(f'fuzz_safety: seed {first}, {a.minutes:g} min, {a.chunk} examples per seed',
          flush=True)
    end = time.monotonic() + 60.0 * a.minutes
    k = examples = 0
    while time.monotonic() < end:
        s = first + k
        count = [0]

        @seed(s)
        @settings(max_examples=a.chunk, deadline=None, database=None, derandomize=False,
                  suppress_health_check=list(HealthCheck), print_blob=True)
        @given(scenarios(st))
        def prop(case) -> None:
            count[0] += 1
            bad = check(run(case))
            assert not bad, f'minimal failing scenario:\n{case.literal()}\nviolations: {bad}'
        try:
            prop()
        except AssertionError as exc:
            print(f'fuzz_safety: VIOLATION with seed {s} (after {examples} examples):\n{exc}',
                  flush=True)
            return 1
        examples += count[0]
        k += 1
        print(f'fuzz_safety: seed {s}: {count[0]} examples, no violation '
              f'({examples} in all)', flush=True)
    print(f'fuzz_safety: {examples} scenarios, seeds {first}..{first + k - 1}: no violation')
    return 0


if __name__ == '__main__':
    sys.exit(main())
