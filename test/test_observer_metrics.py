"""The observer metrics beside false_contacts (issue 13): false_contact_s, free_residual_peak."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collab_joint_force.core import metrics as m
from collab_joint_force.scenarios.measures import compute_one, Series

DT = 0.002


def _series() -> tuple:
    t = np.arange(0.0, 10.0, DT)
    tau = np.where((t >= 6.0) & (t < 7.0), 2.0, 0.0)        # a real contact 6-7 s
    est = 0.05 * np.sin(t) + tau
    est[(t >= 1.0) & (t < 4.0)] += 0.5                       # a held model error 1-4 s
    flag = np.abs(est) > 0.3
    return t, tau, est, flag


def test_false_contact_s_counts_held_time_not_edges() -> None:
    t, tau, est, flag = _series()
    assert m.false_contacts(t, flag, tau, 0.3) == 1
    assert m.false_contact_s(t, flag, tau, 0.3) == pytest.approx(3.0, abs=2 * DT)
    assert m.false_contact_s(t, flag, tau, 0.3, [(0.0, 2.0)]) == pytest.approx(1.0, abs=2 * DT)
    assert m.false_contact_s(t, flag, tau, 0.3, [(5.0, 10.0)]) == 0.0
    # the flag released 80 ms after a real contact ended: release lag, not a false contact
    late = flag | ((t >= 7.0) & (t < 7.08))
    assert m.false_contact_s(t, late, tau, 0.3, [(5.0, 10.0)]) == 0.0
    assert m.false_contact_s(t, late, tau, 0.3, [(5.0, 10.0)], lookback=0.04) == \
        pytest.approx(0.04, abs=2 * DT)


def test_free_residual_peak_only_where_free() -> None:
    t, tau, est, flag = _series()
    assert m.free_residual_peak(t, est, tau, 0.3) == pytest.approx(0.55, abs=1e-3)
    assert m.free_residual_peak(t, est, tau, 0.3, [(5.0, 10.0)]) == pytest.approx(0.05,
                                                                                  abs=1e-3)
    assert math.isnan(m.free_residual_peak(t, est, np.full_like(t, 5.0), 0.3))


def test_scenario_metric_types() -> None:
    t, tau, est, flag = _series()
    nan = np.full(t.shape, math.nan)
    s = Series(t=t, force=np.zeros_like(t), tau_true=tau, est=est, flag=flag,
               fd=np.zeros_like(t), q=nan, q_cmd=nan, q_ref=nan, kv=nan, k_est=nan, phase=nan)
    assert compute_one(s, 'false_contact_s', {}, 0.3) == pytest.approx(3.0, abs=2 * DT)
    assert compute_one(s, 'free_residual_peak', {'windows': [[5.0, 10.0]]}, 0.3) == \
        pytest.approx(0.05, abs=1e-3)
    s.tau_true = None
    assert math.isnan(compute_one(s, 'false_contact_s', {}, 0.3))
