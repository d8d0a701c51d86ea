"""The safety invariants (docs/safety.md) over random whole scenarios (issue 24).

Hypothesis draws scenarios (:func:`safety_harness.scenarios`: stiffness steps x10 up and
down and ramps, surface motion with an abrupt start and any phase, pushes and pulls, Fd steps,
sines and zero, a desired-force publisher that stops, runtime changes of the reaction and of
the limits, ``~/reset`` at random times, dropped, late and repeated messages, sample gaps),
runs each through the nodes' cores without DDS (:func:`safety_harness.run`) and checks every
invariant on every cycle (:func:`safety_harness.check`).  Here a bounded, derandomized set;
``make fuzz ARGS='--minutes 30'`` runs fresh seeds.  Each failure found becomes a case of
``REGRESSIONS``.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
import pathlib
from typing import Callable, Iterator, List

from hypothesis import given, HealthCheck, Phase, settings, strategies as st
import numpy as np
import pytest

from collab_joint_force.core.law import safety
from safety_harness import Case, check, run, scenarios

#: the issue's first case: a surface stiffening x25 under the link while it moves
STIFFENING = Case(duration=4.0, stiffness={'type': 'steps', 'times': [1.2],
                                           'values': [50000.0], 'initial': 2000.0},
                  motion={'type': 'sine', 'amplitude': 0.005236, 'freq_hz': 0.5, 'start': 1.0},
                  fd=1.0, reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296,
                                     'slope': 0.01, 'end': 1.4})
#: the issue's third case: the desired force stops with the reference beyond the surface
FD_GONE = Case(duration=5.0, fd=2.0, fd_stop=1.0, reference=0.35)

#: make fuzz, seed 2680174736: a push just above force_max in free motion with Fd = 0 (the
#: estimate crosses 25 Nm 0.12 s after the step; the check allows the observer's lag)
PUSH_26NM = Case(stiffness=1000.0, disturbance={'type': 'steps', 'times': [2.0],
                                                'values': [26.0], 'initial': 0.0}, fd=0.0,
                 reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01,
                            'end': 1.4})

#: make fuzz, seed 1631007843: a 29 Nm push, and the estimate of one cycle late while the
#: joint yields to it: that period has no new command (the checks judge the yield over 10 ms)
LATE_WHILE_YIELDING = Case(
    duration=2.0, stiffness=1000.0, fd=0.0, late=[804],
    disturbance={'type': 'steps', 'times': [1.05, 1.36, 1.874],
                 'values': [0.0, 29.187190557126073, 0.0], 'initial': 0.0},
    reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01, 'end': 1.4})

#: make fuzz, seed 641091671: a 32 Nm push 5 ms before the estimates stop: the hold judged
#: the load by the last estimate moved by the raw joint torque's change, which had seen the
#: push before the estimate (11 Nm); now against the joint torque through the observer's lag
PUSH_THEN_OBSERVER_GONE = Case(
    duration=2.0, stiffness=1000.0, fd=0.0, et_gaps=[(0.333, 0.28054683338706643)],
    disturbance={'type': 'steps', 'times': [0.328], 'values': [32.01624942128878],
                 'initial': 0.0},
    reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01, 'end': 1.4})

#: make fuzz, seed 2028326081: estimates stop for 45 ms while the joint yields to a 35 Nm pull:
#: nothing is sent until the watchdog holds, 10 ms later (then the hold yields, catching up)
GAP_WHILE_YIELDING = Case(
    duration=2.0, stiffness=1000.0, fd=0.0, resets=[1.266], et_gaps=[(1.966, 0.045)],
    disturbance={'type': 'steps', 'times': [1.017, 1.181, 2.513],
                 'values': [0.0, -34.87417943130978, 0.0], 'initial': 0.0},
    changes=[(1.892, {'collision_reaction': 'ignore'})],
    reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01, 'end': 1.4})

#: make fuzz, seed 2632257074: the same with force_max lowered to 5 Nm at run time
GAP_WHILE_YIELDING_LOW_LIMIT = Case(
    duration=2.0, stiffness=1000.0, fd=0.0, et_gaps=[(1.825, 0.0627), (1.457, 0.0265)],
    disturbance={'type': 'steps', 'times': [0.2, 0.519, 1.8],
                 'values': [0.0, -15.420911589068933, 0.0], 'initial': 0.0},
    changes=[(0.327, {'force_max': 5.0}), (0.9, {'collision_reaction': 'ignore'})],
    reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01, 'end': 1.4})

#: make fuzz, seed 2259412704: a 26 ms touch of a 50000 N/m surface receding faster than the
#: approach (estimate gaps before it): the estimate never showed touch_force (0.1 Nm; peak
#: 0.08), so the stage did not remember the surface, and the law's guarded approach, whose
#: reference had run on to 0.35 rad while in release, advanced into it at 0.25 rad/s; the
#: contact flag (0.89-0.94 s) now counts as a touch (safety.py rule 2)
BRIEF_TOUCH = Case(
    duration=2.0, fd=0.5, reference=0.35, gaps=[(0.2, 0.004), (0.2, 0.004)],
    stiffness={'type': 'steps', 'times': [0.548], 'values': [100000.0], 'initial': 50000.0},
    motion={'type': 'sine', 'amplitude': 0.01, 'freq_hz': 0.3017456124339971, 'phase': 0.0,
            'start': 0.864},
    et_gaps=[(0.492, 0.11795584233020442), (0.2, 0.12783700682828436)])

#: a fresh-clone CI run's derandomized draw (then it depended on the modules loaded): a push
#: of -32 Nm reversing to +8.8 Nm above a lowered force_max (5 Nm); the joint yielded to the
#: old side for the observer's lag after the reversal, which the checker took for holding (a
#: reversal now starts a new stretch, with its grace; the law yields to the new side after it)
REVERSING_PUSH = Case(
    duration=2.0, stiffness={'type': 'steps', 'times': [2.346], 'values': [200.0],
                             'initial': 2000.0},
    disturbance={'type': 'steps', 'times': [1.23, 1.407, 2.144],
                 'values': [-32.3085643879175, 8.813048237374915, -25.876231194423287],
                 'initial': 0.0},
    fd=15.0, reaction='retract',
    changes=[(0.333, {'collision_reaction': 'soften'}), (0.798, {'force_max': 5.0})],
    drops=[230, 1482, 128, 187, 203, 383, 287, 139], late=[6, 245],
    repeats=[696, 722, 265, 478, 952, 774, 1319, 572], gaps=[(1.667, 0.013)])

#: make fuzz ARGS='--minutes 10', seed 4012720091 (after 80 clean examples): a stiffening
#: 10000 -> 50000 N/m under 2.9 Nm, soften under way, a 210 ms estimate gap: the hold (stale
#: input) backs the link off the surface; when it ends (2.504 s) soften resumed its ramp from
#: its start q0, 3.3 mrad into the surface (two envelope steps at v_max): a re-contact at
#: 0.32 rad/s. A reaction now never sends the command back toward the surface (reactions.py)
RESUME_AFTER_HOLD = Case(
    stiffness={'type': 'piecewise_linear', 'times': [1.765, 1.9790389916192952],
               'values': [10000.0, 50000.0]},
    fd=2.9, reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01,
                       'end': 1.4},
    reaction='soften', late=[0], repeats=[0, 0, 0, 0], gaps=[(0.2, 0.004), (0.2, 0.004)],
    et_gaps=[(1.995, 0.21063604251979298)])

#: make fuzz ARGS='--minutes 25', seed 3747462652 (after 80 clean examples): the link grazes a
#: 1000 N/m surface during an estimate gap (true force 3.8 mN at most, 46 ms), the surface
#: then moves in (13 mrad/s) and meets the free link 0.6 s later while the law, guarding its
#: reference at approach_speed, catches up a lag at 10.9 mrad/s: the checker counted the
#: graze as a touch; a contact below touch_force is none the controller can know (checker fix)
GRAZE_THEN_SURFACE_MOVING_IN = Case(
    duration=2.0, stiffness=1000.0,
    motion={'type': 'sine', 'amplitude': 0.0033782652061632203, 'freq_hz': 0.7080003687336203,
            'phase': 8.2334641124138e-97, 'start': 0.46},
    fd=2.9, reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01,
                       'end': 1.4},
    resets=[0.2], drops=[0, 0, 0, 0, 0, 0, 0, 0], repeats=[0, 0, 0, 0, 0, 0],
    et_gaps=[(0.405, 0.171875271700319)])

#: make fuzz ARGS='--minutes 30', seed 2191167807 (after 480 clean examples): a 30.5 Nm push
#: at 1.0 s in free motion under an 88 ms gap of every input, then a 250 ms estimate gap from
#: 1.131 s. The observer resets after a gap over its max_gap (0.05 s) and settles anew from
#: 1.088 s; the cycle's model of what it has seen of the joint torque (ControlCycle._eff_lag,
#: the hold's load) integrated the gap as 20 ms, ran ahead of the restarted estimate, and the
#: hold judged 23.3 Nm against a true 30.25: no yield (force_max 25). Fixed: the lag restarts
#: across a gap over restart_gap, whose default is now the observer's max_gap (was 0.1 s)
PUSH_ACROSS_OBSERVER_RESET = Case(
    duration=2.0, stiffness=1000.0,
    disturbance={'type': 'steps', 'times': [1.0], 'values': [30.491086934239675],
                 'initial': 0.0},
    fd=0.0, reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01,
                       'end': 1.4},
    gaps=[(1.0, 0.08815991284212293)], et_gaps=[(1.131, 0.25049629340292434)])

#: make fuzz ARGS='--minutes 30', seed 823984227 (after 500 clean examples): a checker gap.
#: Fd = 0; the link touches a surface that softens to 500 N/m and recedes; the true force
#: peaks at 0.108 Nm, the estimate at 0.06 (lag, noise) and no contact is flagged, so the
#: stage never knew a touch; the checker took the true force above touch_force for one and
#: demanded approach_speed at the re-contact (0.027 rad/s, following the receding surface).
#: A touch now also needs the controller to have been shown it (safety_harness._shown)
UNSEEN_TOUCH = Case(
    duration=2.0, stiffness={'type': 'steps', 'times': [0.522], 'values': [500.0],
                             'initial': 5000.0},
    motion={'type': 'sine', 'amplitude': 0.006196651325440546, 'freq_hz': 0.42545838633876665,
            'phase': 5.677925062561711, 'start': 0.539},
    fd=0.0, reference={'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01,
                       'end': 1.4},
    changes=[(2.338, {'collision_reaction': 'ignore'}), (0.5, {'collision_reaction': 'ignore'})],
    resets=[0.333, 0.234], drops=[0] * 8, late=[0] * 8, gaps=[(0.2, 0.004), (0.2, 0.004)],
    et_gaps=[(0.398, 0.1360811804279114)])

REGRESSIONS = [STIFFENING, FD_GONE, PUSH_26NM, LATE_WHILE_YIELDING, PUSH_THEN_OBSERVER_GONE,
               GAP_WHILE_YIELDING, GAP_WHILE_YIELDING_LOW_LIMIT, BRIEF_TOUCH, REVERSING_PUSH,
               RESUME_AFTER_HOLD, GRAZE_THEN_SURFACE_MOVING_IN, PUSH_ACROSS_OBSERVER_RESET,
               UNSEEN_TOUCH]
IDS = ['stiffening_moving', 'fd_gone', 'push_26nm', 'late_while_yielding',
       'push_then_observer_gone', 'gap_while_yielding', 'gap_while_yielding_low_limit',
       'brief_touch', 'reversing_push', 'resume_after_hold', 'graze_then_surface_moving_in',
       'push_across_observer_reset', 'unseen_touch']


@pytest.mark.parametrize('case', REGRESSIONS, ids=IDS)
def test_regression_cases_keep_every_invariant(case: Case) -> None:
    assert check(run(case)) == []


def test_without_the_final_stage_the_invariants_fail(monkeypatch: pytest.MonkeyPatch) -> None:
    """The checks can fail: with the stage passing every command through unchanged the
    issue's two cases violate them (held above force_max; pressing again with Fd = 0)."""
    def passthrough(self, c, dt, q_cmd, *args, **kw):
        self.q_last = np.array(q_cmd, dtype=float)
        self.fired = ()
        return self.q_last.copy()
    monkeypatch.setattr(safety.SafetyStage, 'apply', passthrough)
    held = check(run(STIFFENING))
    assert any('force_max' in b for b in held), held
    impacts = check(run(FD_GONE))
    assert any('pressing again' in b for b in impacts), impacts


#: ``make test``: a fixed set (derandomized), not shrunk (a shrink takes minutes of 2-3 s
#: runs: ``make fuzz`` shrinks); the failing case is printed as a ``Case(...)`` literal
BOUNDED = settings(max_examples=int(os.environ.get('CJF_SAFETY_EXAMPLES', '30')),
                   derandomize=True, deadline=None, database=None,
                   phases=(Phase.explicit, Phase.generate),
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@contextlib.contextmanager
def _no_local_constants() -> Iterator[None]:
    """Hypothesis (>= 6.131) draws 5-15 % of its numbers from a pool of the literals of every
    local module in ``sys.modules`` (``providers._get_local_constants``): the derandomized set
    then depends on what else the run imported (a full-suite run drew another case than this
    file alone: 575 vs 829 modules loaded, two different sets of 30) and on every constant of
    the package's source.  Within this the pool is empty (the global one stays), so the set
    depends on the strategy and the seed alone.  Private API of the pinned Hypothesis; its
    cache of permitted constants is cleared on both sides."""
    from hypothesis.internal.conjecture import providers
    from hypothesis.internal.constants_ast import Constants
    saved, empty = providers._get_local_constants, Constants()
    providers.CONSTANTS_CACHE.cache.clear()
    providers._get_local_constants = lambda: empty
    try:
        yield
    finally:
        providers._get_local_constants = saved
        providers.CONSTANTS_CACHE.cache.clear()


def _bounded(body: Callable[[Case], None]) -> None:
    """``body`` on each case of the bounded set (the same draw for every caller)."""
    @BOUNDED
    @given(scenarios(st))
    def each(case: Case) -> None:
        body(case)
    with _no_local_constants():
        each()


def _drawn() -> List[str]:
    cases: List[str] = []
    _bounded(lambda case: cases.append(case.literal()))
    return cases


def test_invariants_hold_in_random_scenarios() -> None:
    def one(case: Case) -> None:
        bad = check(run(case))
        assert not bad, f'{case.literal()}: {bad}'
    _bounded(one)


def test_the_bounded_draw_does_not_depend_on_what_is_loaded(
        tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A local module with numbers of the strategies' ranges imported between two draws
    (another test's imports, in a full-suite run) leaves the set unchanged."""
    before = _drawn()
    (tmp_path / 'cjf_more_constants.py').write_text('N = [{}]\n'.format(', '.join(
        f'{0.2 + 0.013 * i!r}, {7 * i}, {-0.37 * i!r}' for i in range(200))))
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module('cjf_more_constants')
    assert _drawn() == before


def test_case_literal_is_python() -> None:
    c = Case(fd_stop=math.inf, drops=[3])
    assert eval(c.literal(), {'Case': Case, 'math': math}) == c
