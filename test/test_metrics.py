"""core.metrics on synthetic series with known answers (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core import metrics as m

DT = 0.002


def second_order_step(t: np.ndarray, zeta: float, wn: float, y1: float = 1.0) -> np.ndarray:
    """Unit-gain underdamped step response, scaled to ``y1``."""
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    phi = math.acos(zeta)
    y = 1.0 - np.exp(-zeta * wn * t) / math.sqrt(1.0 - zeta ** 2) * np.sin(wd * t + phi)
    return y1 * np.where(t >= 0.0, y, 0.0)


def test_second_order_step_overshoot_and_settling() -> None:
    zeta, wn, fd = 0.3, 20.0, 3.0
    t = np.arange(0.0, 3.0, DT / 20)       # fine grid: the peak is sampled within 1e-5
    y = second_order_step(t, zeta, wn, fd)
    known = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta ** 2))   # 0.3723
    assert m.overshoot_ratio(t, y, 0.0, fd) == pytest.approx(known, abs=1e-5)
    assert m.overshoot(t, y, np.full_like(t, fd)) == pytest.approx(known * fd, abs=1e-4)
    # settling to the 5 % band: the last crossing of |y - fd| = tol, found by bisection on the
    # closed form; the grid answer is the next sample after it
    tol = 0.05 * fd
    ts = m.settling_time(t, y - fd, tol, 0.0)
    f = (lambda s: abs(second_order_step(np.array([s]), zeta, wn, fd)[0] - fd) - tol)
    lo, hi = ts - 2 * (t[1] - t[0]), ts
    assert f(lo) > 0.0 >= f(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    assert ts == pytest.approx(hi, abs=t[1] - t[0])
    # classic envelope estimate -ln(tol/fd sqrt(1 - zeta^2)) / (zeta wn) bounds it from above
    assert ts <= -math.log(0.05 * math.sqrt(1 - zeta ** 2)) / (zeta * wn) + 1e-9


def test_exponential_settling_is_exact() -> None:
    t = np.arange(0.0, 2.0, DT)
    err = 1.0 * np.exp(-t / 0.1)              # |err| <= 0.05 from t = 0.1 ln 20 = 0.2996 s
    ts = m.settling_time(t, err, 0.05, 0.0)
    exact = 0.1 * math.log(20.0)
    assert exact <= ts < exact + DT + 1e-12
    assert m.response_time(t, err, 0.05, 0.0) == ts          # monotone: first entry = settling
    assert m.settling_time(t, err, 2.0, 0.0) == 0.0           # always in the band
    assert m.settling_time(t, np.ones_like(t), 0.05, 0.0) == math.inf


def test_band_overshoot_windows_and_averages() -> None:
    assert m.band([0.2, 0.8, 2.9]).tolist() == pytest.approx([0.05, 0.05, 0.145])
    t = np.arange(0.0, 1.0, DT)
    x = np.where(t < 0.5, 1.0, -3.0)
    assert m.mean_abs(t, x) == pytest.approx(2.0)
    assert m.mean_abs(t, x, (0.0, 0.4)) == pytest.approx(1.0)
    assert m.rms(t, x) == pytest.approx(math.sqrt(5.0))
    assert m.peak(t, x) == 1.0
    assert m.overshoot(t, x, np.zeros_like(t), (0.6, 1.0)) == 0.0
    assert math.isnan(m.mean_abs(t, x, (5.0, 6.0)))
    assert m.std(t, x, [(0.0, 0.2), (0.3, 0.4)]) == 0.0


def test_overshoot_ratio_downward_step_and_errors() -> None:
    t = np.arange(0.0, 1.0, DT)
    y = 3.0 - second_order_step(t, 0.5, 30.0, 3.0)             # 3 -> 0 with 16.3 % overshoot
    assert m.overshoot_ratio(t, y, 3.0, 0.0) == pytest.approx(
        math.exp(-math.pi * 0.5 / math.sqrt(0.75)), abs=2e-3)
    with pytest.raises(ValueError):
        m.overshoot_ratio(t, y, 1.0, 1.0)


def test_recovery_times_per_change() -> None:
    t = np.arange(0.0, 4.0, DT)
    err = np.zeros_like(t)
    err[(t >= 2.0) & (t < 2.1)] = 1.0          # out for 0.1 s after the first change
    err[(t >= 3.0) & (t < 3.25)] = -1.0        # 0.25 s after the second
    rec = m.recovery_times(t, err, 0.05, [2.0, 3.0])
    assert rec == pytest.approx([0.1, 0.25], abs=1e-9)


def test_detection_latency_step_and_ramp() -> None:
    t = np.round(np.arange(0.0, 5.0, DT) + DT, 6)
    tau = np.where((t >= 1.0) & (t <= 2.0), 3.0, 0.0)
    tau = np.where((t >= 3.0) & (t <= 4.0), 5.0 * t - 15.0, tau)
    flag = np.zeros_like(t, dtype=bool)
    flag[(t >= 1.012) & (t <= 2.05)] = True
    flag[(t >= 3.084) & (t <= 4.05)] = True
    assert m.detection_latency(t, tau, flag, 0.3, (0.5, 2.5)) == pytest.approx(0.012)
    # 5 t - 15 >= 0.3 first at t = 3.06
    assert m.crossing_time(t, tau, 0.3, (2.5, 4.5)) == pytest.approx(3.06)
    assert m.detection_latency(t, tau, flag, 0.3, (2.5, 4.5)) == pytest.approx(0.024)
    assert m.detection_latency(t, tau, np.zeros_like(flag), 0.3, (0.5, 2.5)) == math.inf
    assert math.isnan(m.detection_latency(t, tau, flag, 10.0))


def test_false_contacts_and_edges() -> None:
    t = np.round(np.arange(0.0, 3.0, DT), 6)
    tau = np.where((t >= 1.0) & (t <= 1.5), 1.0, 0.0)
    flag = np.zeros_like(t, dtype=bool)
    flag[(t >= 1.01) & (t < 1.6)] = True       # real: true torque above threshold before it
    flag[(t >= 0.3) & (t < 0.31)] = True       # false: nothing there
    flag[(t >= 2.5) & (t < 2.6)] = True        # false
    assert m.rising_edges(t, flag).tolist() == pytest.approx([0.3, 1.01, 2.5])
    assert m.false_contacts(t, flag, tau, 0.3) == 2
    assert m.false_contacts(t, flag, tau, 0.3, windows=[(2.0, 3.0)]) == 1


def test_contact_lost_and_hold() -> None:
    t = np.arange(0.0, 2.0, DT)
    f = np.where((t > 0.5) & ((t < 1.0) | (t > 1.2)), 1.0, 0.0)
    assert m.contact_lost(t, f, 0.0) == 1
    assert m.contact_lost(t, f, 1.1) == 0
    held = m.hold([0.0, 0.5, 1.0, 1.5], [0.2, 0.9], [1.0, 0.0], initial=-1.0)
    assert held.tolist() == [-1.0, 1.0, 0.0, 0.0]
    assert m.hold([0.0, 1.0], [], []).tolist() == [0.0, 0.0]
