"""Graded collision reactions (core/law/reactions.py) and their wiring in ControlCycle.

Closed loop on the simulated joint (plant + observer + ControlCycle, the offline path): a
2.9 Nm contact on 10000 N/m, then a collision handed to ``ControlCycle.collision`` directly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core.law.reactions import (check_reaction, COLLIDED, NORMAL,
                                                   ReactionConfig, Reactions, REACTING, REACTIONS,
                                                   STEP)

PERIOD = 0.002
STEP_MAX = 0.004


class _Status:
    """The fields of ImpedanceStatus the reactions read."""

    def __init__(self, phase: int = 2, fd_eff: float = 2.9, k: float = 625.0) -> None:
        self.phase = np.array([phase])
        self.fd_eff = np.array([fd_eff])
        self.k_env_joint = np.array([k])


# ------------------------------------------------------------------ pure state machine
def test_config_checks_name_the_parameter() -> None:
    assert check_reaction(ReactionConfig()) == []
    bad = check_reaction(ReactionConfig(reaction='run', soften_time=0.0, stop_force=-1.0))
    assert any('collision_reaction' in r for r in bad)
    assert any('soften_time' in r for r in bad)
    assert any('stop_force' in r for r in bad)
    assert check_reaction(ReactionConfig(stop_force=30.0, force_max=25.0))
    assert check_reaction(ReactionConfig(retract_speed=0.5, contact_speed_max=0.4))
    with pytest.raises(ValueError, match='retract_speed'):
        Reactions(ReactionConfig(retract_speed=math.nan), 1)


def test_rising_edge_only_and_ignore_logs() -> None:
    r = Reactions(ReactionConfig(reaction='ignore'), 1)
    z = np.zeros(1)
    q = np.array([0.3])
    r.collision([True], [0.5])
    plan = r.plan(PERIOD, z, q, q, np.array([-3.4]), z, _Status())
    assert plan.mode == STEP and r.state == NORMAL and r.taken == 'ignore'
    assert r.log and r.log[0][0] == 'warning' and 'ignored' in r.log[0][1]
    r.log.clear()
    r.plan(PERIOD, z, q, q, np.array([-3.4]), z, _Status())   # still active: no new event
    assert not r.log and r.events == 1


@pytest.mark.parametrize('name', ['hold', 'soften', 'retract'])
def test_latching_reactions_stay_collided(name: str) -> None:
    r = Reactions(ReactionConfig(reaction=name), 1)
    z, q = np.zeros(1), np.array([0.3046])
    r.collision([True], [0.5])
    for _ in range(int(1.0 / PERIOD)):
        plan = r.plan(PERIOD, np.array([2.9]), q, q, np.array([-3.4]), z, _Status())
        assert plan.mode != STEP
        q = plan.target
        r.collision([False], [0.0])       # the collision clears: the state stays
    assert r.state == COLLIDED and r.taken == name
    if name == 'soften':   # to the surface estimated from F0 / k_hat: q0 - 2.9 / 625
        assert q[0] == pytest.approx(0.3046 - 2.9 / 625.0, abs=1e-12)
    if name == 'retract':
        assert q[0] == pytest.approx(0.3046 - 0.02, abs=1e-12)
    if name == 'hold':
        assert q[0] == 0.3046
    r.reset()
    assert r.state == NORMAL


@pytest.mark.parametrize('name', ['soften', 'retract'])
def test_a_reaction_never_sends_the_command_back_toward_the_surface(name: str) -> None:
    """Soften's ramp and retract's goal are fixed at the collision; a hold on stale input
    (or the safety stage) that backed the command off past them in between must not be undone:
    the reaction continues from the command sent, never toward the surface (the fuzzer's seed
    4012720091: soften resumed its ramp from q0, 3.3 mrad into the surface)."""
    r = Reactions(ReactionConfig(reaction=name, retract_distance=0.002), 1)
    z, q = np.zeros(1), np.array([0.3046])
    r.collision([True], [0.5])
    q = r.plan(PERIOD, np.array([2.9]), q, q, np.array([-3.4]), z, _Status()).target
    backed = q - 0.01                   # a hold backed it off 10 mrad (beyond either goal)
    for _ in range(int(1.0 / PERIOD)):
        plan = r.plan(PERIOD, np.array([2.9]), backed, backed, np.array([0.0]), z, _Status())
        assert plan.mode != STEP and plan.target[0] <= backed[0]
        backed = plan.target
    assert r.state == COLLIDED


def test_hard_limits_stop_whatever_the_reaction() -> None:
    r = Reactions(ReactionConfig(reaction='ignore', force_max=5.0), 1)
    z, q = np.zeros(1), np.array([0.3])
    plan = r.plan(PERIOD, z, q, q, np.array([-5.5]), z, _Status())
    assert r.state == COLLIDED and r.taken == 'force_limit' and r.log[0][0] == 'error'
    assert plan.target[0] == pytest.approx(0.3 - 0.1 * PERIOD)     # backs off while above
    plan = r.plan(PERIOD, z, q, q, np.array([-4.0]), z, _Status())
    assert plan.target[0] == 0.3                                     # then holds
    r.reset()
    r2 = Reactions(ReactionConfig(reaction='ignore', contact_speed_max=0.4), 1)
    r2.plan(PERIOD, z, q, q, np.array([-1.0]), np.array([0.5]), _Status(phase=0))
    assert r2.state == NORMAL                       # free motion: v_max's business
    r2.plan(PERIOD, z, q, q, np.array([-1.0]), np.array([0.5]), _Status(phase=2))
    assert r2.state == COLLIDED and r2.taken == 'speed_limit'


def test_set_config_mid_reaction_is_bumpless() -> None:
    r = Reactions(ReactionConfig(reaction='soften', soften_time=0.5), 1)
    z, q = np.zeros(1), np.array([0.3])
    r.collision([True], [0.5])
    for _ in range(50):
        q = r.plan(PERIOD, z, q, q, np.array([-3.0]), z, _Status()).target
    assert r.frac == pytest.approx(0.2)
    assert r.set_config(ReactionConfig(reaction='hold', soften_time=1.0)) == []
    q2 = r.plan(PERIOD, z, q, q, np.array([-3.0]), z, _Status()).target
    assert abs(q2[0] - q[0]) < 2.9 / 625.0 * PERIOD / 0.5    # the slower rate, from here
    assert r.taken == 'soften'                               # the new choice: next time
    assert r.set_config(ReactionConfig(retract_speed=-1.0))
    assert r.cfg.retract_speed == 0.1                       # rejected: nothing changed


# ------------------------------------------------------------------ closed loop
def _loop(reaction: str, **params: object):
    """Plant, observer, ControlCycle (the offline path's objects) pressing 2.9 Nm on
    10000 N/m; returns a stepping closure and the cycle."""
    from collab_joint_force.params import node_config
    from collab_joint_force.core.law.cycle import ControlCycle
    from collab_joint_force.core.law.controller import ImpedanceController
    from collab_joint_force.core.observer.momentum import MomentumObserver
    from collab_joint_force.core.sim.plant import FlexibleJointPlant
    from collab_joint_force.nodes import impedance_controller as ctrl
    from collab_joint_force.nodes import observer as obs_node
    from collab_joint_force.nodes import sim_bridge
    bc = node_config(sim_bridge.SCHEMA, sim_bridge.validate, {
        'surface_position': 0.3, 'surface_stiffness': 10000.0, 'q0': 0.296})
    oc = node_config(obs_node.SCHEMA, obs_node.validate, {'collision_threshold': 0.08})
    cc = node_config(ctrl.SCHEMA, ctrl.validate, {'collision_reaction': reaction, **params})
    surface, dist = sim_bridge.environment(bc)
    plant = FlexibleJointPlant(sim_bridge.plant_config(bc), surface, dist, seed=0)
    plant.reset(bc['q0'])
    obs = MomentumObserver(obs_node.build_model(oc), obs_node.observer_params(oc),
                           obs_node.contact_params(oc))
    core = ImpedanceController(ctrl.law_config(cc), 1, cc['link_length'], cc['surface_side'])
    clock = [0.0]
    out: list = []
    cyc = ControlCycle(core, 1, cc, ctrl.reaction_config(cc), lambda: clock[0],
                       lambda q, s, k: out.append(q[0]))
    state = {'q_cmd': 0.296, 'ref': 0.296}

    def step(fd: float = 2.9) -> dict:
        plant.step(PERIOD, state['q_cmd'])
        ns = int(round(plant.t * 1e9))
        t = ns * 1e-9
        clock[0] = t
        m, g = plant.measure(), plant.truth()
        a = np.array(((m.position,), (m.velocity,), (m.effort,)), dtype=float)
        cyc.joint_state(ns, t, a[0], a[1])
        cyc.desired_force(np.array([fd]))
        state['ref'] = min(0.296 + 0.01 * t, 1.4)
        cyc.reference(np.array([state['ref']]))
        res = obs.step(t, a[0], a[1], a[2])
        out.clear()
        cyc.estimate(ns, res.r.copy())
        cyc.contact(bool(res.contact.any()))
        if out:
            state['q_cmd'] = out[-1]
        return {'t': t, 'F': g.contact_force, 'q': g.q, 'q_cmd': state['q_cmd'], 'ns': ns}

    return step, cyc, plant


def _press(step) -> dict:
    for _ in range(int(1.2 / PERIOD)):
        s = step()
    assert s['F'] == pytest.approx(2.9, abs=0.1)
    return s


def _hit(cyc, s: dict) -> None:
    cyc.collision(s['ns'], np.array([True]), np.array([1.0]))


def test_hold_freezes_the_command_and_reset_resumes_without_a_jump() -> None:
    step, cyc, _ = _loop('hold')
    s = _press(step)
    _hit(cyc, s)
    cmds = [step()['q_cmd'] for _ in range(200)]
    assert cyc.reactions.state == COLLIDED and cyc.reactions.taken == 'hold'
    assert max(cmds) - min(cmds) == 0.0
    before = cmds[-1]
    assert cyc.reset() == 'collided'
    after = [step()['q_cmd'] for _ in range(300)]
    steps = np.abs(np.diff([before] + after))
    assert steps.max() <= STEP_MAX and steps[0] < 1e-4       # no jump, then the law again
    assert cyc.reactions.state == NORMAL


@pytest.mark.parametrize('name', REACTIONS)
def test_reset_from_every_state_has_no_jump(name: str) -> None:
    step, cyc, _ = _loop(name)
    s = _press(step)
    for when in ('normal', 'reacting', 'collided'):
        if when != 'normal':
            _hit(cyc, s)
            n = 5 if when == 'reacting' else 400
            for _ in range(n):
                s = step()
        before = s['q_cmd']
        cyc.reset()
        assert cyc.reactions.state == NORMAL
        s = step()
        assert abs(s['q_cmd'] - before) <= STEP_MAX
        cyc.collision(s['ns'], np.array([False]), np.array([0.0]))
        for _ in range(300):
            s = step()


def test_soften_ramps_the_surface_force_to_zero_keeping_contact() -> None:
    step, cyc, plant = _loop('soften', soften_time=0.4)
    s = _press(step)
    _hit(cyc, s)
    trace = [step() for _ in range(int(0.5 / PERIOD))]
    assert cyc.reactions.state == COLLIDED
    assert trace[int(0.2 / PERIOD)]['F'] == pytest.approx(2.9 / 2, abs=0.4)   # half way
    assert trace[-1]['F'] < 0.3
    # at the surface (0.3 rad) up to the stiffness estimate's error (20 %: 0.9 mrad)
    assert abs(trace[-1]['q'] - 0.3) < 0.2 * 2.9 / 625.0


def test_retract_backs_away_then_holds() -> None:
    step, cyc, _ = _loop('retract', retract_distance=0.01, retract_speed=0.05)
    s = _press(step)
    q0 = s['q_cmd']
    _hit(cyc, s)
    trace = [step() for _ in range(int(0.5 / PERIOD))]
    assert cyc.reactions.state == COLLIDED
    assert trace[-1]['q_cmd'] == pytest.approx(q0 - 0.01, abs=1e-12)
    assert trace[-1]['F'] == 0.0
    speeds = np.abs(np.diff([q0] + [x['q_cmd'] for x in trace])) / PERIOD
    assert speeds.max() <= 0.05 + 1e-9


def test_stop_and_resume_caps_the_force_and_resumes_when_clear() -> None:
    step, cyc, plant = _loop('stop_and_resume', stop_force=0.5)
    s = _press(step)
    _hit(cyc, s)
    for _ in range(int(0.6 / PERIOD)):
        s = step()
    assert cyc.reactions.state == REACTING
    assert s['F'] == pytest.approx(0.5, abs=0.1)               # the small force held
    cyc.collision(s['ns'], np.array([False]), np.array([0.0]))
    for _ in range(50):
        step(fd=0.0)
    assert cyc.reactions.state == REACTING                     # still touching the surface
    # the obstacle leaves: the surface goes away, the contact is released, free motion
    from collab_joint_force.core.sim.environment import Surface
    plant.set_surface(Surface(position=0.3, stiffness=0.0))
    for _ in range(int(1.0 / PERIOD)):
        step(fd=0.0)
    assert cyc.reactions.state == NORMAL


def test_force_limit_stops_whatever_the_reaction() -> None:
    step, cyc, plant = _loop('ignore', force_max=21.0, fd_max=20.0)
    _press(step)
    for _ in range(int(1.0 / PERIOD)):
        s = step(fd=19.9)
    assert cyc.reactions.state == NORMAL and s['F'] > 19.0
    # a push on top: the measured force goes above the limit
    plant.set_disturbance(-3.0)
    cmds = [step(fd=19.9)['q_cmd'] for _ in range(int(0.5 / PERIOD))]
    assert cyc.reactions.taken == 'force_limit' and cyc.reactions.state == COLLIDED
    assert np.abs(np.diff(cmds)).max() <= STEP_MAX


def test_reaction_commands_stay_in_the_envelope() -> None:
    # retract far and fast: the envelope (q_min, step_max) bounds what is sent
    step, cyc, _ = _loop('retract', retract_distance=0.5, retract_speed=0.3, step_max=0.0005,
                         q_min=0.28)
    s = _press(step)
    _hit(cyc, s)
    cmds = [s['q_cmd']] + [step()['q_cmd'] for _ in range(int(0.6 / PERIOD))]
    assert np.abs(np.diff(cmds)).max() <= 0.0005 + 1e-12
    assert min(cmds) >= 0.28 and cmds[-1] == pytest.approx(0.28)
    assert cyc.reactions.state == COLLIDED                   # stopped at the limit


def test_collision_older_than_the_last_is_dropped() -> None:
    step, cyc, _ = _loop('hold')
    s = _press(step)
    cyc.collision(s['ns'], np.array([False]), np.array([0.0]))
    cyc.collision(s['ns'] - 2_000_000, np.array([True]), np.array([1.0]))
    step()
    assert cyc.reactions.state == NORMAL


def test_bag_replay_feeds_the_collision_topic_to_the_same_rules() -> None:
    """The offline controller stage decodes a recorded ``collision`` like the node."""
    from collab_joint_force import cdr
    from collab_joint_force.replay.controller_stage import ControllerStage
    stage = ControllerStage({'collision_reaction': 'hold'})
    names = ['joint1/active', 'joint1/residual', 'joint1/threshold', 'joint1/expected']
    msg = cdr.encode_joint_state((5, 0), names, position=[1.0, 0.6, 0.3, -2.9])
    stage.process('/collision', 1, msg)
    assert stage.cyc.reactions.active.tolist() == [True]
    assert stage.cyc.reactions.residual.tolist() == [0.6]
    stage.process('/collision', 2, cdr.encode_joint_state((5, 0), names[:1], position=[1.0]))
    assert stage.rejected == 1                       # no residual: refused, not applied
