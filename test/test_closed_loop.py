"""The one closed-loop stepper (collab_joint_force/core/closed_loop.py), no ROS: its order of
events (the node runner's) and the paths through it, built as the sweep builds it.

The loop presses 2.9 Nm on a still 10000 N/m surface, starting 1 mm before it with the
reference moving in at 2.5 mm/s (the still_* scenarios' approach).
"""

from __future__ import annotations

from typing import Any, List

import numpy as np
import pytest

from collab_joint_force.core.closed_loop import ClosedLoop, LoopStep
from collab_joint_force.core.law.reactions import COLLIDED, NORMAL
from collab_joint_force.core.law.status import PHASE_CONTACT, PHASE_FREE, PHASE_ONSET
from collab_joint_force.core.sim.plant import FlexibleJointPlant
from collab_joint_force.params import node_config
from collab_joint_force.schemas import impedance_controller as ctrl, observer, sim_bridge

Q0 = 0.296
FD = 2.9


def _loop(bridge: Any = None, controller: Any = None, fd: float = FD) -> ClosedLoop:
    bc = node_config(sim_bridge.SCHEMA, sim_bridge.validate, dict(
        {'surface_position': 0.3, 'surface_stiffness': 10000.0, 'q0': Q0}, **(bridge or {})))
    oc = node_config(observer.SCHEMA, observer.validate, {'collision_threshold': 0.08})
    cc = node_config(ctrl.SCHEMA, ctrl.validate, controller or {})
    surface, disturbance = sim_bridge.environment(bc)
    plant = FlexibleJointPlant(sim_bridge.plant_config(bc), surface, disturbance, seed=0)
    return ClosedLoop(plant, observer.build_cycle(oc), ctrl.build_controller(cc), cc,
                      ctrl.reaction_config(cc), lambda t: fd, lambda t: Q0 + 0.01 * t,
                      q0=bc['q0'], period=1.0 / bc['rate'], q_min=bc['q_min'],
                      q_max=bc['q_max'])


def _run(loop: ClosedLoop, seconds: float) -> List[LoopStep]:
    return [loop.step() for _ in range(int(round(seconds / loop.period)))]


def test_the_loop_tracks_the_desired_force() -> None:
    loop = _loop()
    steps = _run(loop, 2.0)
    assert loop.steps == len(steps) and loop.holds == 0
    assert [s.ns for s in steps[:2]] == [2_000_000, 4_000_000]
    late = [s for s in steps if s.t > 1.5]
    assert all(s.status is not None and s.status.phase[0] == PHASE_CONTACT for s in late)
    force = np.array([s.truth.contact_force for s in late])
    assert abs(force.mean() - FD) < 0.05 and np.abs(force - FD).max() < 0.3


def test_a_changed_contact_flag_reaches_the_law_one_cycle_later() -> None:
    """The observer publishes external_torque before contact: the cycle of the first flagged
    estimate still runs on the old flag, the next one sees the onset."""
    steps = _run(_loop(), 1.0)
    k = next(i for i, s in enumerate(steps) if s.sample.contact)
    assert steps[k].sample.contact_changed
    assert steps[k].status.phase[0] == PHASE_FREE
    assert steps[k + 1].status.phase[0] == PHASE_ONSET


def test_the_expectation_reaches_the_observer_one_cycle_late() -> None:
    """The detector holds, for each estimate, the controller's expected torque of the
    previous cycle (as over DDS), bit for bit."""
    steps = _run(_loop(), 1.0)
    assert not np.any(steps[0].sample.expected)          # nothing expected yet
    pairs = [(a, b) for a, b in zip(steps, steps[1:]) if a.status is not None]
    assert len(pairs) == len(steps) - 1
    assert any(np.any(a.status.expected != 0.0) for a, _ in pairs)
    for a, b in pairs:
        assert b.sample.expected.tobytes() == a.status.expected.tobytes()


def test_a_push_is_a_collision_the_reaction_acts_on() -> None:
    """The collision path: a 1 Nm push during the contact (the hand of push_hold) is flagged by the
    detector against the expectation, and the graded reaction (hold) acts from the next cycle
    on: the command never moves toward the surface again, and it backs off while the hand
    presses the link above the desired force (the final safety stage's rule for a latched
    state, ``docs/safety.md``); without the push nothing is flagged."""
    push = {'disturbance': '{type: steps, times: [1.5], values: [-1.0], initial: 0.0}'}
    calm = _run(_loop(controller={'collision_reaction': 'hold'}), 2.0)
    assert not any(s.sample.collision.active[0] for s in calm if s.sample.collision)
    assert {s.reaction for s in calm} == {NORMAL}
    steps = _run(_loop(push, {'collision_reaction': 'hold'}), 2.0)
    k = next(i for i, s in enumerate(steps) if s.sample.collision and
             s.sample.collision.active[0])
    assert steps[k].t > 1.5 and steps[k].reaction == NORMAL     # acted on from the next cycle
    assert steps[k + 1].reaction == COLLIDED
    held = [s.q_cmd for s in steps[k + 1:]]        # the surface is on the + side
    assert held and all(b <= a for a, b in zip(held, held[1:])), 'moved toward the surface'
    assert held[-1] < held[0], 'pressed above Fd, and did not back off'


def test_a_sample_without_an_estimate_makes_no_cycle() -> None:
    """A rejected observer sample (here: a non-finite torque reading) publishes nothing: no
    controller cycle, the servo keeps the last command; the next sample cycles again."""
    loop = _loop()
    _run(loop, 0.2)
    real = loop.observer.sample
    loop.observer.sample = lambda t, q, qd, tau: real(t, q, qd, tau * np.nan)
    cycles, q_cmd = loop.control.cycles, loop.q_cmd
    st = loop.step()
    loop.observer.sample = real
    assert st.sample.status == 'rejected' and st.status is None and st.reaction is None
    assert loop.control.cycles == cycles and loop.q_cmd == q_cmd
    nxt = loop.step()
    assert nxt.q_cmd == q_cmd and nxt.status is not None and loop.control.cycles == cycles + 1


def test_one_joint_only() -> None:
    loop = _loop()
    with pytest.raises(ValueError, match='one joint'):
        ClosedLoop(loop.plant, loop.observer, ctrl.build_controller(node_config(
            ctrl.SCHEMA, ctrl.validate, {'joint_names': ['a', 'b']})), {}, None, float, float,
            q0=0.0, period=0.002, q_min=-1.0, q_max=1.0)
