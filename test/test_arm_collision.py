"""Collision localization on the 7-joint arm (issue 26, item 4): random pushes on random links
of the simulated arm holding its posture, the nominal observer on its measurements, the link
named by :func:`~collab_joint_force.core.observer.localize.colliding_link` on the residual.

The issue's target is >= 95 % of 100 random pushes named correctly and a 5 N push detected
within 30 ms; the default suite runs 30 pushes (the simulated arm costs ~0.6 s of CPU per
simulated second) and the same draw with ``CJF_ARM_PUSHES=100``.
"""

from __future__ import annotations

import os

import numpy as np

from collab_joint_force.arm.panda import FLANGE, JOINT_NAMES, JOINTS, panda_urdf, READY
from collab_joint_force.arm.plant import ArmPlant, LinkPush
from collab_joint_force.core.observer.localize import colliding_link, WINDOW
from collab_joint_force.params import defaults
from collab_joint_force.schemas import observer as schema

PUSHES = int(os.environ.get('CJF_ARM_PUSHES', '30'))
THRESHOLD = 0.3      # Nm, the observer's collision_threshold for this test (paper: 0.2-0.3)


def test_colliding_link_rule() -> None:
    assert colliding_link([0.5, -0.4, 0.1, 0.0]) == 2
    assert colliding_link([3.0, -2.0, 0.1, 0.02]) == 2      # 0.1 > 1 % of 3 Nm, 0.02 is not
    assert colliding_link([3.0, -2.0, 0.1, 0.04]) == 3
    assert colliding_link([30.0, -2.0, 0.1, 0.2]) == 1      # 1 % of 30 Nm is 0.3
    assert colliding_link([0.01, 0.02, 0.0]) == -1


RADIUS = 0.06       # m: the Panda's links are shells of about this radius about their axis


def _push(rng: np.random.Generator) -> LinkPush:
    """A push where a hand meets link ``i``: a point on the shell of radius RADIUS about the
    segment from the link's joint to the next one (the flange for link 7), a force of 5-20 N
    in a random direction."""
    link = int(rng.integers(1, 8))
    end = np.array(JOINTS[link][1] if link < 7 else (0.0, 0.0, FLANGE))
    along = rng.uniform(0.2, 1.0) * end
    radial = rng.normal(size=3)
    axis = end / np.linalg.norm(end) if np.linalg.norm(end) > 0 else np.array([0, 0, 1.0])
    radial -= axis * (radial @ axis)
    point = along + RADIUS * radial / np.linalg.norm(radial)
    direction = rng.normal(size=3)
    force = rng.uniform(5.0, 20.0) * direction / np.linalg.norm(direction)
    return LinkPush(f'panda_link{link}', tuple(point), tuple(force), 0.1, 0.1)


def test_random_pushes_localized_and_detected_fast() -> None:
    rng = np.random.default_rng(26)
    urdf = panda_urdf()
    cfg = defaults(schema.SCHEMA)
    cfg.update(model='urdf', robot_description=urdf, joint_names=list(JOINT_NAMES),
               collision_threshold=THRESHOLD)
    right, named, delays, missed = 0, [], [], []
    cycle_right, cycle_named = 0, []     # the observer cycle's own link (what the node sends)
    plant = ArmPlant(urdf, READY)
    for k in range(PUSHES):
        push = _push(rng)
        plant.reset(READY)
        plant.pushes = [push]
        cycle = schema.build_cycle(cfg)
        link, t_detect, before = -1, None, np.zeros(7)
        for i in range(1, 101):       # 0.2 s: 0.1 s before the push, 0.1 s of it
            plant.step(0.002, np.array(READY))
            m = plant.measure()
            s = cycle.sample(m.t, m.position, m.velocity, m.effort)
            if m.t < push.start:
                before = s.r
            elif t_detect is None and s.result.contact.any():   # the detector's own flag
                t_detect = m.t - push.start
            if i == 100:
                link = colliding_link(s.r - before)
        truth = int(push.link[-1]) - 1
        named.append((truth, link))
        right += link == truth
        if t_detect is not None:      # the cycle names a link of a flagged collision only
            cycle_named.append((truth, s.link - 1))
            cycle_right += s.link - 1 == truth
        if t_detect is None:
            _, jp = plant.model.point_jacobian(np.array(READY), push.link, np.array(push.point))
            missed.append(float(np.abs(jp.T @ np.array(push.force)).max()))
        else:
            delays.append(t_detect)
    share = right / PUSHES
    cycle_share = cycle_right / max(len(cycle_named), 1)
    print(f'observer cycle (first {1e3 * WINDOW:.0f} ms of the collision): {cycle_right}/'
          f'{len(cycle_named)} flagged pushes named right ({cycle_share:.0%}); wrong: '
          f'{[(t + 1, n + 1) for t, n in cycle_named if t != n]}')
    print(f'arm collision: {right}/{PUSHES} links named right ({share:.0%}), '
          f'{len(missed)} not flagged, '
          f'detection delay median {1e3 * np.median(delays):.1f} ms, '
          f'max {1e3 * max(delays):.1f} ms; wrong: '
          f'{[(t + 1, n + 1) for t, n in named if t != n]}; missed: largest joint torque '
          f'{[round(m, 3) for m in missed]} Nm')
    assert share >= 0.95, named
    assert cycle_share >= 0.95, cycle_named
    # a push goes undetected only when no joint feels the threshold (5 N on a short lever)
    assert all(m < THRESHOLD * 1.5 for m in missed), missed


def test_end_effector_push_detected_within_30_ms() -> None:
    """The issue's detection target: 5 N at the flange, 12 directions, each flagged by the
    observer's contact detector (collision_threshold 0.3 Nm) within 30 ms."""
    urdf = panda_urdf()
    cfg = defaults(schema.SCHEMA)
    cfg.update(model='urdf', robot_description=urdf, joint_names=list(JOINT_NAMES),
               collision_threshold=THRESHOLD)
    plant = ArmPlant(urdf, READY)
    rng = np.random.default_rng(5)
    delays = []
    for _ in range(12):
        d = rng.normal(size=3)
        plant.reset(READY)
        force = tuple(5.0 * d / np.linalg.norm(d))
        plant.pushes = [LinkPush('panda_flange', (0.0, 0.0, 0.0), force, 0.05, 0.1)]
        cycle = schema.build_cycle(cfg)
        delay = None
        for _ in range(60):
            plant.step(0.002, np.array(READY))
            m = plant.measure()
            s = cycle.sample(m.t, m.position, m.velocity, m.effort)
            if delay is None and m.t >= 0.05 and s.result.contact.any():
                delay = m.t - 0.05
        delays.append(delay)
    print(f'arm: 5 N at the flange detected after {[round(1e3 * d, 1) for d in delays]} ms')
    assert all(d is not None and d <= 0.03 for d in delays), delays


def test_hand_on_link4_in_free_motion_and_while_pressing() -> None:
    """The demo's two hand scenarios: the loop names link 4 both while the flange moves
    freely (the residual's motion part kept out by the rule's window) and while it presses 10 N
    (the intended contact is the law's expectation, not a collision)."""
    from collab_joint_force.scenarios import arm_demo
    for name in ('arm_hand_free', 'arm_hand_press'):
        _, _, metrics, _ = arm_demo.run_one((name, 'ours'))
        print(f'{name}: {metrics}')
        assert metrics['link'] == 4.0 and metrics['collision_delay'] < 0.05, metrics
