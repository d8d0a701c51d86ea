"""The end-effector force law on the simulated 7-joint arm (issue 26, item 3): the single joint's
variable impedance law on the flange's virtual joint (``arm/cartesian.py``), the commands
through differential inverse kinematics, the observer on all seven joints
(``scenarios/arm.py``).

Targets of the issue, on a still 10000 N/m plane with Fd = 10 N: steady mean |ef| <= 0.2 N
(from 1 s after the first contact) and onset overshoot <= 1 N at the law's own approach. The
moving plane (2 mm at 0.3 Hz) against the constant-impedance baseline runs with ``-m slow``
(~25 s of CPU).
"""

from __future__ import annotations

import numpy as np
import pytest

from collab_joint_force.scenarios.arm import press

BASELINE = {'law': 'constant', 'lag_comp': 'none', 'k_env_max': 10000.0,
            'collision_reaction': 'ignore'}


def _mean_ef(r, t_from: float) -> float:
    late = r.t > t_from
    return float(np.abs(r.force[late] - r.desired[late]).mean())


def test_still_surface_10_newton() -> None:
    r = press(3.0, lambda t: 10.0)
    tc = r.contact_start()
    assert tc < 1.5, f'no contact by 1.5 s (first at {tc})'
    ef, overshoot = _mean_ef(r, tc + 1.0), float(np.max(r.force - r.desired))
    print(f'arm, still 10000 N/m, Fd 10 N: mean |ef| {ef:.3f} N, overshoot {overshoot:.2f} N')
    assert ef <= 0.2 and overshoot <= 1.0
    # the law's own estimate of the normal force (through J^T, damped) is the true one
    late = r.t > tc + 1.0
    assert np.nanmean(np.abs(r.estimate[late] - r.force[late])) < 0.2


@pytest.mark.slow
def test_moving_surface_against_the_baseline() -> None:
    motion = {'type': 'sine', 'amplitude': 0.002, 'freq_hz': 0.3, 'start': 2.0}
    ours = press(6.0, lambda t: 10.0, motion=motion)
    base = press(6.0, lambda t: 10.0, motion=motion, law=BASELINE)
    e_ours, e_base = _mean_ef(ours, 2.0), _mean_ef(base, 2.0)
    print(f'arm, 10000 N/m moving 2 mm at 0.3 Hz, Fd 10 N: mean |ef| ours {e_ours:.3f} N, '
          f'baseline {e_base:.3f} N')
    assert np.all(ours.force[ours.t > 2.0] > 0.0), 'contact lost'
    assert e_ours < e_base


def test_mapping_keeps_every_joint_in_its_envelope() -> None:
    """Whatever the law asks (a jump, a non-finite value, a target out of reach), the joint
    commands move at most step_max a cycle, stay within the URDF's limits and stay finite."""
    from collab_joint_force.arm.cartesian import NormalForceMap
    from collab_joint_force.arm.panda import panda_urdf, READY
    from collab_joint_force.arm.urdf import UrdfModel
    model = UrdfModel(panda_urdf())
    fmap = NormalForceMap(model, READY)
    prev = fmap.q_cmd.copy()
    for theta in [0.5, 0.5, float('nan'), -3.0, 40.0, 40.0, float('inf')] + [40.0] * 300:
        q = fmap.command(theta, step_max=0.004)
        assert np.isfinite(q).all()
        assert np.abs(q - prev).max() <= 0.004 + 1e-12
        assert np.all(q >= model.q_lower) and np.all(q <= model.q_upper)
        prev = q


@pytest.mark.slow
def test_the_sweeps_arm_row_scores_a_cell_against_the_baseline_and_the_bound(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``sweep.arm_row`` on a short still cell and the bound of its moving twin: ours and the
    baseline scored alike, the bound (1/2) A w^2 tau^2 k from the configured delays."""
    from collab_joint_force.sweep import arm_row
    monkeypatch.setattr(arm_row, 'DURATION', 2.5)
    t_delay = arm_row.tau()
    assert 0.05 < t_delay < 0.1, t_delay
    still, moving = [c for c in arm_row.cells() if c['stiffness'] == 10000.0]
    r = arm_row.run_cell(still, t_delay)
    assert r['class'] == 'still' and r['ours']['contact_lost'] == 0
    assert r['ours']['steady_ef'] < 0.2 and r['baseline']['steady_ef'] < 0.2, r
    assert r['vs_baseline'] == r['ours']['steady_ef'] / r['baseline']['steady_ef']
    w = 2.0 * np.pi * arm_row.FREQ
    assert moving['motion']['amplitude'] == arm_row.AMPLITUDE
    expected = 0.5 * arm_row.AMPLITUDE * w * w * t_delay ** 2 * 10000.0
    assert abs(expected - 0.168) < 0.01      # the README's figure for 10000 N/m
