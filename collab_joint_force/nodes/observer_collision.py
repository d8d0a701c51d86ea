"""The observer node's collision flags: ``expected_torque`` in, ``collision`` out.

The rule is :mod:`collab_joint_force.core.observer.collision` (residual ``estimate - expected``
against ``collision_threshold``, with the contact flag's hysteresis and minimum duration), run
by the node's :class:`~collab_joint_force.core.observer.cycle.ObserverCycle` on each estimate;
this part of the observer node hands the cycle its expectations: it subscribes
``expected_torque`` (sensor_msgs/JointState, ``effort`` = the external torque the controller
expects, stamped with the joint state of its cycle) and publishes ``collision``
(sensor_msgs/JointState as a named vector, the package's ``~/status`` convention):
``name`` = for each joint ``<joint>/active``, ``<joint>/residual``, ``<joint>/threshold``,
``<joint>/expected``; ``position`` their values (1.0 / 0.0, Nm; ``expected`` the expectation
the residual was taken against: the controller's plus the drift the detector followed, see
``collision_drift_rate``), and on an arm ``collision/link``, the link the collision is on
(1-based along the chain, 0: none; :mod:`collab_joint_force.core.observer.localize`);
``header.stamp`` = the stamp of the joint state whose estimate gave these values (on a change:
the one that changed the state). Published on every change of a joint's flag or of the link
named, and at ``contact_rate`` while any is active
(the bag replay's observer stage emits the same messages on the same rule, bag time for the
rate).
"""

from __future__ import annotations

from typing import Any, Dict, Tuple

import numpy as np
from sensor_msgs.msg import JointState

from collab_joint_force import qos
from collab_joint_force.conversions import expected_array, JointMatcher, MessageError, stamp_key
from collab_joint_force.cdr import decode_joint_state
from collab_joint_force.core.observer.collision import CollisionResult
from collab_joint_force.core.observer.contact import ContactParams
from collab_joint_force.core.observer.cycle import ObserverCycle
from collab_joint_force.schemas.observer import collision_names, collision_values, thresholds


class NodeCollision:
    """The collision part of the observer ``node`` (publisher, subscription, message state);
    the detector is the ``cycle``'s, ``params`` its contact parameters (the thresholds)."""

    def __init__(self, node: Any, joints: Any, cycle: ObserverCycle, params: ContactParams,
                 raw: bool) -> None:
        self.node = node
        self.cycle = cycle
        self.core = cycle.collision
        self.matcher = JointMatcher(list(joints))
        self._thr = thresholds(params, self.core.n)
        self._msg = JointState()
        self._msg.name = collision_names(joints)
        self._last: CollisionResult | None = None
        self._link = 0
        self._had_expectation = False
        self.rejected = 0
        self.last_reason = ''
        self.pub = node.create_publisher(JointState, 'collision', qos.STATE)
        node.create_subscription(JointState, 'expected_torque', self._on_expected,
                                 qos.CONTROL_SUB, raw=raw)

    def reconfigure(self, params: ContactParams, timeout: float, drift_rate: float) -> None:
        """New detector parameters (validated by the node), the state kept."""
        self.core.set_params(params, timeout, drift_rate)
        self._thr = thresholds(params, self.core.n)

    def _on_expected(self, msg: Any) -> None:
        try:
            if isinstance(msg, bytes):
                msg = decode_joint_state(msg)
            e = expected_array(msg, self.matcher)
        except MessageError as exc:
            self.rejected += 1
            self.last_reason = f'expected_torque: {exc}'
            return
        self.cycle.expect(stamp_key(msg.header.stamp) * 1e-9, e)

    def show(self, stamp: Any, res: CollisionResult, link: int = 0) -> None:
        """The cycle's result for the estimate of the joint state stamped ``stamp``, and the
        link it names (an arm's; 0: none)."""
        self._had_expectation |= not res.stale
        self._last = res
        m = self._msg.header.stamp
        m.sec, m.nanosec = stamp.sec, stamp.nanosec
        changed = res.changed or link != self._link
        self._link = link
        if changed:
            self.publish()

    def publish(self) -> None:
        """The last values, when there are any (the steady timer and every change)."""
        if self._last is None:
            return
        self._msg.position = collision_values(self._last, self._thr, self._link)
        self.pub.publish(self._msg)

    def on_timer(self) -> None:
        """At ``contact_rate``: republished while any joint is active."""
        if self._last is not None and self._last.active.any():
            self.publish()

    def diagnostics(self) -> Tuple[int, str, Dict[str, Any]]:
        """``(level, message, values)`` for ``/diagnostics``: the collision state."""
        res = self._last
        active = [] if res is None else [bool(a) for a in res.active]
        values: Dict[str, Any] = {
            'collision': active, 'collision_events': self.core.events,
            'collision_residual': [] if res is None else list(np.round(res.residual, 4)),
            'expected_torque': [] if res is None else list(np.round(res.expected, 4)),
            'expectations': self.core.expectations,
            'collision_rule': ('residual (estimate - expected_torque)' if not self.core.stale
                               else 'no fresh expected_torque: |estimate|, as contact'),
        }
        level, message = 0, ''
        if any(active):
            level, message = 1, 'collision on ' + str(
                [j for j, a in zip(self.matcher.names, active) if a])
            if self._link:
                values['collision_link'] = self._link
                message += (f'; on the link after {self.matcher.names[self._link - 1]} '
                            f'(link {self._link})')
        if self.core.stale and self._had_expectation:
            level = 1
            stale = ('expected_torque stale (controller gone?): collision falls back to '
                     '|estimate| > collision_threshold')
            message = f'{message}; {stale}' if message else stale
        if self.rejected:
            values['expected_rejected'] = self.rejected
            values['expected_last_rejected'] = self.last_reason
        return level, message, values
