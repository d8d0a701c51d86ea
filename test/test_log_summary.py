"""Repeated holds and observer resets under load: the first logged in full, the rest told in
one summary line per window (how many, over what window, the longest), the counts exact."""

from __future__ import annotations

import math

import pytest

from conftest import spin_until
from test_controller_bad_input import _Log


def test_recurring_logs_the_first_and_summarises_the_rest() -> None:
    from collab_joint_force.nodes.runtime import Recurring
    r = Recurring(window=10.0)
    assert r.occur(100.0) is True
    r.length(0.07)
    for k, gap in enumerate((0.34, 0.1, 0.2)):
        assert r.occur(101.0 + k) is False
        r.length(gap)
    assert r.summary(105.0) is None                       # window still open
    assert r.summary(110.5) == '3 more in the last 10.5 s (longest 0.34 s, 0.71 s in all)'
    assert r.summary(111.0) is None
    assert r.occur(112.0) is True                         # a new window: in full again
    r.length(0.05)
    assert r.summary(130.0) is None                       # nothing was left out of it
    assert (r.count, r.longest) == (5, 0.34)


def test_controller_holds_one_line_then_a_summary(context: object, executor: object) -> None:
    from test_impedance_controller_node import _setup
    ctl, rig = _setup(context, executor)
    rig.run(executor, 20)
    log = _Log()
    ctl.get_logger = lambda: log
    for _ in range(5):                    # five short observer stalls, each a hold and resume
        rig.run(executor, 10, with_estimate=False)
        rig.run(executor, 5)
        assert not rig.stale(executor)
    assert log.lines == ['holding position: external_torque stale']
    ctl._holds.window = 0.0               # the window is over
    diags: list = []
    from diagnostic_msgs.msg import DiagnosticArray
    from collab_joint_force import qos
    rig.node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, qos.DIAGNOSTICS)
    ctl._publish_diagnostics()
    assert len(log.lines) == 2 and log.lines[1].startswith('holds: 4 more in the last '), log
    assert 'longest' in log.lines[1] and log.lines[1].endswith('; now running')
    assert ctl._holds.count == 5 and ctl.holds >= 5

    def reported() -> bool:
        for arr in diags:
            kv = {v.key: v.value for v in arr.status[0].values}
            if kv.get('hold_episodes') == '5':
                return float(kv['longest_hold_s']) > 0.0
        return False
    assert spin_until(executor, reported, 5.0)


def test_observer_resets_one_line_then_a_summary(context: object, executor: object) -> None:
    from test_observer_node import _Feed, _observer, _run
    node = _observer(context)
    feed = _Feed(context)
    executor.add_node(node)
    executor.add_node(feed.node)
    assert spin_until(executor, lambda: feed.pub.get_subscription_count() > 0, timeout=5.0)
    _run(executor, feed, 0.0, 20)
    log = _Log()
    node.get_logger = lambda: log
    for jump in (0.07, 0.34, 0.2):        # sample gaps beyond max_gap (0.05 s): resets
        feed.t += jump - 0.002
        _run(executor, feed, 0.0, 5)
    assert node._resets == 3
    assert len(log.lines) == 1 and log.lines[0].startswith('observer reset: sample gap')
    node._reset_log.window = 0.0
    node._publish_diagnostics()
    assert len(log.lines) == 2 and log.lines[1].startswith(
        'observer resets (sample gaps): 2 more in the last '), log.lines
    assert 'longest 0.34 s' in log.lines[1]
    assert node._reset_log.longest == pytest.approx(0.34, abs=1e-6)
    assert math.isfinite(feed.out[-1].effort[0])
