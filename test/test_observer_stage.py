"""The replay's observer stage: the node's collision messages from the bag's expectations."""

from __future__ import annotations

import numpy as np

from collab_joint_force import cdr
from collab_joint_force.cdr import decode_joint_state
from collab_joint_force.core.dynamics import SingleJoint
from collab_joint_force.replay.observer_stage import ObserverStage

T0 = 1_000_000_000


def _feed(stage: ObserverStage, n: int, push: range, expect_from: int) -> list:
    """Joint states of a link held still, a 1 Nm push over ``push``; the controller's
    expectation (0 Nm) after each joint state from sample ``expect_from`` on."""
    g = float(SingleJoint().gravity(0.3))
    out = []
    for k in range(n):
        t = T0 + k * 2_000_000
        stamp = divmod(t, 10 ** 9)
        tau = g - (1.0 if k in push else 0.0)
        js = cdr.encode_joint_state(stamp, ['joint1'], [0.3], [0.0], [tau])
        out += stage.process('/joint_states', t, js)
        if k >= expect_from:
            out += stage.process('/expected_torque', t + 1000,
                                 cdr.encode_joint_state(stamp, ['joint1'], effort=[0.0]))
    return out


def test_collision_on_each_change_and_at_contact_rate_while_active() -> None:
    stage = ObserverStage({'contact_rate': 20.0})
    out = _feed(stage, 1500, range(500, 1000), 0)
    col = [(when, decode_joint_state(d)) for topic, when, d in out if topic == '/collision']
    active = [v.position[0] for _, v in col]
    # on, then every 50 ms of bag time while on (1 s: ~19 more), then off; nothing while off
    assert active[0] == 1.0 and active[-1] == 0.0 and set(active[1:-1]) == {1.0}
    gaps = np.diff([w for w, _ in col[:-1]])
    assert 15 <= len(gaps) <= 21 and gaps.min() >= 50_000_000
    names = col[0][1].name
    assert list(names) == ['joint1/active', 'joint1/residual', 'joint1/threshold',
                           'joint1/expected']
    assert all(v.header.stamp.sec * 10 ** 9 + v.header.stamp.nanosec == w for w, v in col)
    order = [topic for topic, when, _ in out if when == col[0][0]]
    assert order == ['/external_torque', '/contact', '/collision']   # the node's order
    assert stage.summary()['expectations'] == 1500


def test_expectation_against_the_estimate() -> None:
    """An expected 1 Nm push is no collision; without the controller it is (stale: |r|)."""
    stage = ObserverStage({'expected_timeout': 0.05})
    g = float(SingleJoint().gravity(0.3))
    out = []
    for k in range(600):
        t = T0 + k * 2_000_000
        stamp = divmod(t, 10 ** 9)
        js = cdr.encode_joint_state(stamp, ['joint1'], [0.3], [0.0], [g - (1.0 if k > 100
                                                                           else 0.0)])
        out += stage.process('/joint_states', t, js)
        if k < 300:
            out += stage.process('/expected_torque', t + 1000, cdr.encode_joint_state(
                stamp, ['joint1'], effort=[1.0 if k > 100 else 0.0]))
    col = [decode_joint_state(d) for topic, _, d in out if topic == '/collision']
    assert len(col) >= 1 and col[0].position[0] == 1.0
    on = col[0].header.stamp.sec + col[0].header.stamp.nanosec * 1e-9
    assert on > (T0 + 300 * 2_000_000) * 1e-9 + 0.05        # only once the expectation is stale
