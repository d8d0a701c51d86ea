"""The arm's payload identification (issue 26, item 1): an unannounced 1 kg at 5 cm beyond the
flange on the simulated Panda, the nominal observer's residual over a slow free motion through
several postures, the fit of ``arm/payload.py``; then the observer with the identified model.

Target of the issue: after the identification the estimate's RMS error <= 0.1 Nm on every
joint along a free 7-joint trajectory (here 4 s of it; the issue's 60 s is not run yet).
"""

from __future__ import annotations

import numpy as np
import pytest

from collab_joint_force.arm.panda import panda_urdf, READY
from collab_joint_force.arm.payload import PayloadFit
from collab_joint_force.arm.urdf import UrdfModel
from collab_joint_force.scenarios.arm import payload_experiment


def test_payload_identified_and_the_estimate_cleared() -> None:
    run = payload_experiment(4.0)
    p, rms_before, rms_after = run.payload, run.before, run.after
    assert p is not None, 'the motion did not make the payload observable'
    print(f'arm payload: identified {p.mass:.3f} kg at {np.round(p.com, 4)} m (true 1 kg at '
          f'0.107 + 0.05 m on z), fit rms {p.rms:.3f} Nm from {p.samples} samples')
    assert abs(p.mass - 1.0) < 0.05
    assert abs(p.com[2] - 0.157) < 0.01 and abs(p.com[0]) < 0.01 and abs(p.com[1]) < 0.01
    print(f'arm payload: estimate RMS per joint before {np.round(rms_before, 3)} Nm, after '
          f'{np.round(rms_after, 3)} Nm')
    assert rms_before.max() > 0.5          # the payload was there to find
    assert rms_after.max() <= 0.1


def test_fit_refused_without_the_motion() -> None:
    fit = PayloadFit(UrdfModel(panda_urdf()))
    for _ in range(50):
        fit.add(np.array(READY), np.zeros(7))
    assert fit.solve() is None


def test_the_window_adds_what_it_finds_to_the_payload_the_model_carries() -> None:
    """A model carrying 0.4 kg at z 0.10 m while the arm carries 1 kg at z 0.157 m: the
    residual is the difference's weight (r = -Y_last(q) delta); the window's fit returns the
    total, and refuses a window without posture changes."""
    from collab_joint_force.arm.payload import PayloadWindow
    model = UrdfModel(panda_urdf())
    win = PayloadWindow(model, window=10.0, every=1, settle=0.0)
    fit = PayloadFit(model)
    rng = np.random.default_rng(3)
    true_first = np.array([1.0, 0.0, 0.0, 0.157])          # (m, m c): 1 kg at z 0.157
    carried = np.array([0.4, 0.0, 0.0, 0.04])              # 0.4 kg at z 0.10
    for k in range(200):
        q = np.array(READY) + rng.uniform(-0.5, 0.5, 7)
        win.add(0.01 * k, q, -fit.regressor(q) @ (true_first - carried))
    p, why = win.fit(0.4, (0.0, 0.0, 0.10))
    assert p is not None, why
    assert abs(p.mass - 1.0) < 1e-6 and abs(p.com[2] - 0.157) < 1e-6, p
    still = PayloadWindow(model, window=10.0, every=1, settle=0.0)
    for k in range(200):
        still.add(0.01 * k, np.array(READY), np.zeros(7))
    p, why = still.fit(0.0, (0.0, 0.0, 0.0))
    assert p is None and 'postures' in why


@pytest.mark.slow
def test_sixty_seconds_after_the_identification_without_a_false_contact() -> None:
    """The issue's target over its 60 s: after the identification (4 s of motion), the same
    7-joint motion for 60 s with the identified model: RMS error <= 0.1 Nm on every joint and
    the contact flag never up (no force is applied)."""
    run = payload_experiment(4.0, check_seconds=60.0)
    assert run.payload is not None
    print(f'arm payload, 60 s after identify: RMS {np.round(run.after, 3)} Nm, peak '
          f'{run.peak:.3f} Nm, contact flag up {run.false_contact_s:.3f} s')
    assert run.after.max() <= 0.1
    assert run.false_contact_s == 0.0
