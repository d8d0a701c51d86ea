"""What keeps the force controller safe when its stiffness estimate or its force error go wrong.

Found by the soak (docs/robustness.md): a moving surface biases the stiffness estimate low, and
an underestimated stiffness makes the contact loop oscillate and bounce. Two mechanisms, each
tested here against a run without it, so that each test fails when its mechanism is gone:

* an oscillating force error raises the scheduled stiffness (``OscillationDetector``);
* having given up on a persistent force error (``ef_max``), the command backs away from the
  surface until the force is at most Fd, instead of holding wherever it was.

Closed loops use test_impedance_core's ``Loop`` (30 Hz servo, spring, observer-like filter).
"""

import math

import numpy as np
import pytest

from collab_joint_force.core.law.estimator import OscillationDetector
from collab_joint_force.core.law.status import PHASE_HOLD
from test_impedance_core import DT, Loop, approach, make, run


# ---------------------------------------------------------------------------- detector
def _fires(ef: np.ndarray, dt: float = DT, band: float = 0.15) -> list:
    det = OscillationDetector((1,), band, 0.4, 4)
    return [i for i, e in enumerate(ef) if det.update(np.array([e]), dt) is not None]


def test_detector_fires_on_a_fast_oscillation_within_two_periods():
    t = np.arange(0.0, 3.0, DT)
    hits = _fires(0.3 * np.sin(2 * math.pi * 4.0 * t))
    assert hits, 'a 4 Hz, 0.3 Nm oscillation was not detected'
    assert hits[0] * DT <= 2.0 / 4.0 + 0.05          # 4 half-cycles of 0.125 s
    assert len(hits) >= 4                             # it keeps firing while it lasts


@pytest.mark.parametrize('what', ['slow sine', 'small fast sine', 'one overshoot', 'noise'])
def test_detector_quiet_on_what_tracking_does(what):
    t = np.arange(0.0, 30.0, DT)
    rng = np.random.default_rng(1)
    ef = {
        'slow sine': 1.0 * np.sin(2 * math.pi * 0.5 * t),         # a sine Fd, 1 Nm error
        'small fast sine': 0.1 * np.sin(2 * math.pi * 6.0 * t),   # inside the band
        'one overshoot': 2.0 * np.exp(-t / 0.05) * np.cos(2 * math.pi * 3.0 * t),
        'noise': 0.04 * rng.standard_normal(t.size),
    }[what]
    assert _fires(ef) == []


def test_detector_counts_only_consecutive_quick_half_cycles():
    # half-cycles 0.5 s apart (1 Hz) never fire, however many there are
    ef = np.repeat(np.tile([0.5, -0.5], 20), int(0.5 / DT))
    assert _fires(ef) == []


# ---------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize('kv_true,kv_prior', [(8000.0, 1000.0), (100000.0, 10000.0)])
def test_oscillation_raises_an_underestimated_stiffness(kv_true, kv_prior):
    """Learning frozen at a prior 8-10x too soft: unstable without the detector."""
    def trial(gain):
        ctl = make(kv_prior, est_open_time=0.0, est_fd_rate=1e9, osc_k_gain=gain)
        loop = Loop(kv_true)
        ctl.reset([loop.q])
        t, f, _ = run(ctl, loop, 5.0, lambda t: 2.9, approach())
        late = t > 3.5
        return float(np.max(np.abs(f[late] - 2.9))), ctl
    err_off, _ = trial(1.0)
    err_on, ctl = trial(2.5)
    assert err_off > 1.0, f'the check is moot: without the detector the error is {err_off}'
    assert err_on < 0.05, f'still {err_on:.3f} Nm off 1.5 s after the oscillation'
    assert ctl.osc_events[0] >= 1
    assert ctl.k_env[0] >= 0.4 * kv_true


def test_gave_up_backs_off_to_the_desired_force_then_holds():
    """The surface lunges 0.1 rad into the joint (15 Nm on 2000 N/m): ef_max gives up."""
    def trial(speed):
        ctl = make(2000.0, ef_max=5.0, ef_max_time=0.02, backoff_speed=speed)
        loop = Loop(2000.0)
        ctl.reset([loop.q])

        def lunge(i, t, c, lp):
            if abs(t - 1.5) < DT / 2:
                lp.qe -= 0.1
        t, f, q = run(ctl, loop, 4.0, lambda t: 3.0, approach(), lunge)
        return t, f, q, ctl
    t, f, q, ctl = trial(0.05)
    assert ctl.phase[0] == PHASE_HOLD, 'the scenario did not make it give up'
    last = t > 3.5
    assert np.max(f[last]) <= 3.0 + 0.3, f'held at {np.max(f[last]):.2f} Nm'
    assert np.ptp(q[last]) == 0.0, 'the command still moves after backing off'
    # without backing off (a crawl of 1e-4 rad/s) it holds deep inside, as it used to
    _, f_old, _, _ = trial(1e-4)
    assert np.max(f_old[last]) > 5.0, 'the check is moot: holding in place was safe here'


# ---------------------------------------------------------------------------- estimator
K_SPRING = 500.0                     # 8000 N/m at the 0.25 m link end [Nm/rad]
CASES = {   # five spring increments (dx, dF), then a bad one
    # a long motion following a moving surface (1 mrad of it the surface's), 0.03 Nm: reads
    # 0.06 k
    'follows a moving surface': [(0.1 / K_SPRING, 0.1)] * 5 + [(0.03 / K_SPRING + 1e-3, 0.03)],
    # increments as small as they come (a sine Fd), then force noise on a short motion: 0.05
    # Nm over 2.1e-5 rad reads 4.8 k
    'noise on a short motion': [(0.03 / K_SPRING, 0.03)] * 5 + [(2.1e-5, 0.05)],
}


def _feed(increments: list) -> float:
    from collab_joint_force.core.law.estimator import StiffnessEstimator
    est = StiffnessEstimator((1,), K_SPRING, 10.0, 1e5, 0.7, 0.03, 2e-5, 10.0)
    on = np.array([True])
    x, f = 0.0, 1.0
    est.update(np.array([x]), np.array([f]), on, 0.01)
    for dx, df in increments:
        x, f = x + dx, f + df
        est.update(np.array([x]), np.array([f]), on, 0.01)
    assert est.samples[0] == len(increments)
    return float(est.k[0]) / K_SPRING


def _least_squares(increments: list, reverse: bool) -> float:
    """What least squares with the same forgetting reads: dF dx / dx^2, reversed dF^2 / dF dx."""
    num = den = 0.0
    for dx, df in increments:
        num = 0.7 * num + (df * df if reverse else df * dx)
        den = 0.7 * den + (df * dx if reverse else dx * dx)
    return num / den / K_SPRING


@pytest.mark.parametrize('what', sorted(CASES))
def test_estimator_not_dragged_far_by_one_bad_increment(what):
    incs = CASES[what]
    assert abs(_feed(incs[:5]) - 1.0) < 1e-9                # exact on spring increments
    k = _feed(incs)
    assert abs(k - 1.0) < 0.25, f'one increment that {what} moved k to {k:.2f} of it'


def test_each_least_squares_is_dragged_by_one_of_the_two():
    """Why the weights (the checks above are not moot): weighed by dx^2 the surface-following
    increment drags the estimate far down, weighed by dF^2 the noisy one far up."""
    a, b = CASES['follows a moving surface'], CASES['noise on a short motion']
    assert _least_squares(a, reverse=False) < 0.5 < _least_squares(a, reverse=True)
    assert _least_squares(b, reverse=True) > 1.5 > _least_squares(b, reverse=False)


def test_gave_up_backs_off_only_on_good_input():
    """Backing off follows the measured force: with a bad estimate it stays (not blind)."""
    ctl = make(2000.0, ef_max=5.0, ef_max_time=0.02)
    loop = Loop(2000.0)
    ctl.reset([loop.q])

    def lunge(i, t, c, lp):
        if abs(t - 1.5) < DT / 2:
            lp.qe -= 0.1
    run(ctl, loop, 1.7, lambda t: 3.0, approach(), lunge)
    assert ctl.phase[0] == PHASE_HOLD
    q0 = float(ctl.q_out[0])
    tau_big = -20.0      # the surface at +q pushes back: measured force 20 Nm > Fd
    for tau, moves in ((math.nan, False), (tau_big, True)):
        before = float(ctl.q_out[0])
        for _ in range(10):
            out, _ = ctl.step(DT, [loop.q], [0.0], [tau], [True], [3.0], [loop.q])
        assert np.all(np.isfinite(out))
        assert (float(ctl.q_out[0]) < before - 1e-6) == moves, (tau, before, ctl.q_out)
    assert float(ctl.q_out[0]) < q0
