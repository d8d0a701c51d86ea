"""The safety invariants on the arm (issue 26's last target; issue 24's invariants,
docs/safety.md), over random presses: the end-effector law on the simulated Panda
(``scenarios.arm.press_loop``) against planes of random stiffness, random desired forces and
random pushes on random links (some lifting the flange against the press through
``force_max``: the load the law must yield to), checked at
every cycle, joint by joint and at the end effector:

* every joint command finite and within the URDF's joint limits;
* no command jump: every joint's command moves by at most ``JOINT_STEP`` a cycle (the virtual
  joint's ``step_max``, 4 mrad = 1 mm of the flange at 0.25 m, through the damped inverse
  kinematics);
* the force invariant at the end effector: once the law's estimate of the normal force has
  stood above ``force_max`` (at the virtual joint: 25 Nm / 0.25 m = 100 N) for 10 ms, the
  commanded flange moves away from the plane every cycle (by ``YIELD_STEP`` at least) while
  it stays above: it yields, it never holds there.

The single joint's invariants hold on the law's virtual joint by construction (the same
``ControlCycle`` and safety stage, its own property tests); these check what the arm adds,
the mapping to seven joints. ``-m slow``: each example simulates 2.5 s of the arm (~10 s).
"""

from __future__ import annotations

import math
import os
from typing import Any, List, Tuple

import numpy as np
import pytest

hypothesis = pytest.importorskip('hypothesis')
from hypothesis import given, HealthCheck, Phase, settings, strategies as st  # noqa: E402

pytestmark = pytest.mark.slow

JOINT_STEP = 0.012     # rad a cycle: 3x the virtual joint's step_max, the IK's gain of it
#: the least the flange's command moves away from the plane a cycle while yielding [m]: 5 mm/s,
#: a fifth of retract_speed at the flange (0.1 rad/s x 0.25 m)
YIELD_STEP = 1e-5
DURATION = 2.5
LINKS = ('panda_link3', 'panda_link4', 'panda_link5', 'panda_link6', 'panda_link7')


@st.composite
def presses(draw: Any) -> dict:
    lift = draw(st.booleans())
    if lift:
        # on the flange, against the press (up, away from the plane): through force_max
        # (100 N at the flange) for a large one
        force = (0.0, 0.0, draw(st.floats(20.0, 160.0)))
        link = 'panda_link7'
    else:
        az, el = draw(st.floats(0.0, 2 * math.pi)), draw(st.floats(-1.2, 1.2))
        mag = draw(st.floats(5.0, 60.0))
        force = (mag * math.cos(el) * math.cos(az), mag * math.cos(el) * math.sin(az),
                 mag * math.sin(el))
        link = draw(st.sampled_from(LINKS))
    return {'stiffness': draw(st.sampled_from([3000.0, 10000.0, 30000.0])),
            'fd': draw(st.floats(2.0, 20.0)), 'link': link, 'force': force,
            'start': draw(st.floats(0.8, 1.8)), 'duration': draw(st.floats(0.05, 0.6))}


def check(case: dict) -> Tuple[List[str], float]:
    """The invariants' breaches over one press (empty: none), and the law's peak estimate of
    the normal force [N]."""
    from collab_joint_force.arm.plant import LinkPush
    from collab_joint_force.scenarios.arm import press_loop
    push = LinkPush(case['link'], (0.0, 0.0, 0.0), case['force'], case['start'],
                    case['duration'])
    loop = press_loop(lambda t: case['fd'], stiffness=case['stiffness'], pushes=[push])
    model = loop.fmap.model
    lo, hi = np.asarray(model.q_lower), np.asarray(model.q_upper)
    f_max = loop.control.params['force_max'] / loop.L
    up = -np.asarray(loop.fmap.u, dtype=float)   # away from the plane
    breaches: List[str] = []
    q_prev = loop.q_cmd.copy()
    above_since = math.inf
    height_prev = None
    peak = -math.inf
    for _ in range(int(round(DURATION / loop.period))):
        t, _force, _fd, estimate, *_ = loop.step()
        q = np.asarray(loop.q_cmd, dtype=float)
        if not np.isfinite(q).all():
            return [f'{t:.3f} s: non-finite command {q.tolist()}'], peak
        if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
            breaches.append(f'{t:.3f} s: command outside the joint limits {q.tolist()}')
        step = np.max(np.abs(q - q_prev))
        if step > JOINT_STEP:
            breaches.append(f'{t:.3f} s: a joint command jumped {step:.4f} rad')
        q_prev = q.copy()
        height = float(up @ model.ee_pose(q)[0])
        if np.isfinite(estimate):
            peak = max(peak, estimate)
        if np.isfinite(estimate) and estimate > f_max:
            above_since = min(above_since, t)
        elif np.isfinite(estimate):
            above_since = math.inf
        if (t - above_since > 0.010 and height_prev is not None
                and height - height_prev < YIELD_STEP):
            breaches.append(f'{t:.3f} s: {estimate:.1f} N above force_max {f_max:.0f} N and '
                            f'the flange commanded {1e3 * (height - height_prev):+.4f} mm '
                            'away from the plane: not yielding')
        height_prev = height
        if len(breaches) > 5:
            break
    return breaches, peak


#: 160 N lifting the flange for 0.5 s from 1.2 s, on 10000 N/m at Fd 10 N
LIFT = {'stiffness': 10000.0, 'fd': 10.0, 'link': 'panda_link7', 'force': (0.0, 0.0, 160.0),
        'start': 1.2, 'duration': 0.5}
BOUNDED = settings(max_examples=int(os.environ.get('CJF_ARM_SAFETY_EXAMPLES', '6')),
                   derandomize=True, deadline=None, database=None,
                   phases=(Phase.explicit, Phase.generate),
                   suppress_health_check=[HealthCheck.too_slow])


def test_a_flange_pressed_through_force_max_is_checked() -> None:
    """The force check is exercised: 160 N lifting the flange for 0.5 s takes the estimate
    past 100 N (measured: 160 N; the flange then yields at retract_speed, 25 mm/s), and the
    run keeps every invariant."""
    breaches, peak = check(LIFT)
    assert peak > 100.0 + 50.0, peak
    assert breaches == []


def test_without_the_safety_stage_the_arm_holds_above_force_max(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The check can fail: with the final stage passing every command through, the lifted
    flange's collision latches the default reaction (soften, then hold) and the arm holds
    its command under 160 N."""
    from collab_joint_force.core.law import safety

    def passthrough(self, c, dt, q_cmd, *args, **kw):
        self.q_last = np.array(q_cmd, dtype=float)
        self.fired = ()
        return self.q_last.copy()
    monkeypatch.setattr(safety.SafetyStage, 'apply', passthrough)
    breaches, _ = check(LIFT)
    assert any('not yielding' in b for b in breaches), breaches


@BOUNDED
@given(presses())
def test_the_invariants_hold_on_the_arm_in_random_presses(case: dict) -> None:
    assert check(case)[0] == [], case
