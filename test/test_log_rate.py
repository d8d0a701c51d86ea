"""The observer and the bridge under a flood of bad input: counted, logged once a second, reported.

(The controller's: test_controller_bad_input.py.) 300 bad messages, sent one at a time as fast
as the node takes them: every one is counted, at most one log line a second comes of them, and
/diagnostics says WARN with the count.
"""

from __future__ import annotations

import math
import time

from conftest import spin_until
from test_controller_bad_input import _Log

N = 300


def _diag_reports(diags: list, name_part: str, count: int) -> bool:
    for arr in diags:
        for st in arr.status:
            kv = {v.key: v.value for v in st.values}
            if name_part in st.name and int(kv.get('rejected', 0)) >= count \
                    and st.level >= bytes([1]):
                return True
    return False


def _with_diagnostics(executor: object, node: object, feed_node: object) -> list:
    """Spin ``node`` beside ``feed_node``; the /diagnostics the feed receives."""
    from diagnostic_msgs.msg import DiagnosticArray
    from collab_joint_force import qos
    executor.add_node(node)
    executor.add_node(feed_node)
    diags: list = []
    feed_node.create_subscription(DiagnosticArray, '/diagnostics', diags.append,
                                  qos.DIAGNOSTICS)
    return diags


def _flood(executor: object, node: object, send: object) -> float:
    n0, t0 = node._bad.count, time.monotonic()
    for _ in range(N):
        n = node._bad.count
        send()
        assert spin_until(executor, lambda: node._bad.count > n, timeout=5.0)
    assert node._bad.count - n0 == N
    return time.monotonic() - t0


def test_observer_flood_of_bad_joint_states(context: object, executor: object) -> None:
    from test_observer_node import _Feed, _observer, _run
    obs = _observer(context)
    feed = _Feed(context)
    diags = _with_diagnostics(executor, obs, feed.node)
    assert spin_until(executor, lambda: feed.pub.get_subscription_count() > 0, timeout=5.0)
    _run(executor, feed, 0.0, 5)
    log = _Log()
    obs.get_logger = lambda: log
    elapsed = _flood(executor, obs, lambda: feed.send(0.0, position=[math.nan]))
    lines = [m for m in log.lines if 'rejected' in m]
    assert 1 <= len(lines) <= math.ceil(elapsed) + 1, \
        f'{len(lines)} log lines for {N} bad joint states in {elapsed:.1f} s'
    assert spin_until(executor, lambda: _diag_reports(diags, 'observer', N), timeout=3.0)
    _run(executor, feed, 0.0, 5)      # and it serves the good input that follows
    assert all(math.isfinite(v) for m in feed.out for v in m.effort)


def test_bridge_flood_of_bad_commands(context: object, executor: object) -> None:
    from std_msgs.msg import Float64MultiArray
    from test_sim_bridge_node import _bridge, _Probe
    bridge = _bridge(context)
    probe = _Probe(context)
    diags = _with_diagnostics(executor, bridge, probe.node)
    assert spin_until(executor, lambda: probe.cmd.get_subscription_count() > 0, timeout=5.0)
    probe.command(0.1)
    assert spin_until(executor, lambda: bridge.q_cmd == 0.1, timeout=5.0)
    log = _Log()
    bridge.get_logger = lambda: log
    elapsed = _flood(executor, bridge,
                     lambda: probe.cmd.publish(Float64MultiArray(data=[math.nan])))
    assert 1 <= len(log.lines) <= math.ceil(elapsed) + 1, \
        f'{len(log.lines)} log lines for {N} bad commands in {elapsed:.1f} s'
    assert bridge.q_cmd == 0.1
    assert spin_until(executor, lambda: _diag_reports(diags, 'sim joint', N), timeout=3.0)
