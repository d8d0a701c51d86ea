"""The observer core on the simulated joint (no ROS): 60 s of free motion, no false contact.

Issue 3: no false contact in 60 s of free motion (a sinusoidal trajectory through the
workspace) at the paper's 0.3 Nm threshold, with friction compensation on and a 10 % error in
the friction model; torque noise and quantization on, the default dual-encoder joint torque.
Also the paper's 4.1 disturbance seen through the plant's sensors, as a cross-check of the
demo's ``paper_4_1`` figures at the paper's own Ka = 2000.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from collab_joint_force.core.observer.contact import ContactParams
from collab_joint_force.core.sim.environment import Disturbance
from collab_joint_force.core.observer.momentum import MomentumObserver, ObserverParams
from collab_joint_force.core.sim.plant import FlexibleJointPlant, PlantConfig

DT = 0.002


def _run(seconds: float, reference, error: float = 1.0, disturbance=None, seed: int = 0,
         Ka: float = 2000.0, source: str = 'joint_torque'):
    """Plant and observer at 2 ms; the observer's friction model is the plant's times
    ``error``. With ``source='motor_current'`` (sensorless) the observer models the whole
    drive: reflected motor inertia J N^2 on top of the link, motor plus link friction."""
    cfg = PlantConfig(effort_source=source)
    plant = FlexibleJointPlant(cfg, None, disturbance, seed=seed)
    plant.reset(reference(0.0))
    fc, fv = cfg.link_coulomb, cfg.link_viscous
    model = cfg.link_model()
    if source == 'motor_current':
        fc, fv = fc + cfg.motor_coulomb, fv + cfg.motor_viscous
        model = dataclasses.replace(
            cfg, link_inertia_extra=cfg.motor_inertia * cfg.gear_ratio ** 2).link_model()
    zeta = 1.0
    obs = MomentumObserver(model, ObserverParams(
        Ka=Ka, Kb=2.0 * zeta / math.sqrt(Ka), friction_fc=fc * error,
        friction_fv=fv * error), ContactParams(threshold=0.3))
    n = int(round(seconds / DT))
    t = np.empty(n)
    r = np.empty(n)
    truth = np.empty(n)
    flags = np.zeros(n, dtype=bool)
    for k in range(n):
        plant.step(DT, reference(plant.t + DT))
        m = plant.measure()
        res = obs.step(m.t, [m.position], [m.velocity], [m.effort])
        t[k], r[k], flags[k] = m.t, res.r[0], res.contact[0]
        truth[k] = plant.truth().tau_ext
    return t, r, truth, flags


@pytest.mark.parametrize('source', ['joint_torque', 'motor_current'])
@pytest.mark.parametrize('error', [0.9, 1.1])
def test_no_false_contact_in_60s_free_motion(error: float, source: str) -> None:
    # through the workspace: 0.6 rad peak to peak at 0.25 Hz (peak 0.47 rad/s) plus a slower
    # 0.05 Hz sweep, so velocity reversals (where Coulomb friction flips) come often
    def ref(t: float) -> float:
        return 0.3 * math.sin(2 * math.pi * 0.25 * t) + 0.4 * math.sin(2 * math.pi * 0.05 * t)
    t, r, truth, flags = _run(60.0, ref, error, source=source)
    assert np.all(truth == 0.0)
    peak = float(np.max(np.abs(r[t > 0.5])))
    print(f'{source}, friction model x{error}: peak |r| {peak:.3f} Nm in free motion, '
          f'std {np.std(r[t > 0.5]):.4f} Nm')
    assert not flags.any(), f'false contact: peak |r| {peak:.3f} Nm vs threshold 0.3 Nm'
    assert peak < 0.2, f'peak |r| {peak:.3f} Nm leaves less than 1/3 margin to 0.3 Nm'


def test_paper_4_1_disturbance_through_the_sensors() -> None:
    t, r, truth, flags = _run(5.0, lambda t: 0.0, disturbance=Disturbance({'type': 'paper_eq15'}))
    plateau = (t > 1.5) & (t < 2.0)
    err = float(np.mean(np.abs(r[plateau] - truth[plateau])))
    over = float(np.max(r[(t > 1.0) & (t < 2.0)]) - 3.0) / 3.0
    print(f'Ka 2000: plateau |err| {err:.4f} Nm, overshoot {over * 100:.2f} %')
    assert err < 0.05
    assert over < 0.02
    onset = t[np.argmax(flags & (t > 0.9))]
    assert 1.0 < onset < 1.0 + 0.025, f'step flagged {1e3 * (onset - 1.0):.1f} ms after onset'
