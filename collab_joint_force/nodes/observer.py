"""``observer``: joint states in, estimated external torque and contact flags out.

Subscribes ``joint_states`` (sensor_msgs/JointState). Publishes ``external_torque``
(sensor_msgs/JointState: the input's names and stamp, ``effort`` = estimated external torque on
each joint [Nm], the convention franka_ros2 uses), ``contact`` (std_msgs/Bool: any joint in
contact, on every change and at ``contact_rate``), ``collision`` (the residual against the
controller's ``expected_torque``, which it subscribes: :mod:`.observer_collision`) and
``/diagnostics``; subscribes the bridge's ``torque_resolution`` for the resolution check
(:mod:`.observer_resolution`). Service ``~/identify``
(std_srvs/Trigger): payload and friction identification from the last free motion, applied
through the parameters (:mod:`.observer_identify`).

The per-sample path is :class:`collab_joint_force.core.observer.cycle.ObserverCycle` (the
observer of paper eqs. 3-7, the identification, the contact flag, the collision detector),
built once by :func:`collab_joint_force.schemas.observer.build_cycle` from the validated
parameters; this node only declares them, converts messages, calls the cycle and publishes what
it returns. Parameter path: node -> ``schemas.observer`` (config -> core parameters) -> the
cycle's cores (``_apply``: ``set_model`` / ``set_gains`` / ``reconfigure``).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from collab_joint_force import qos
from collab_joint_force.conversions import JointMatcher, MessageError, joint_state_arrays
from collab_joint_force.cdr import DECODERS, decode_joint_state
from collab_joint_force.core.observer.cycle import ObserverCycle
from collab_joint_force.core.observer.momentum import MomentumObserver
from collab_joint_force.nodes.observer_collision import NodeCollision
from collab_joint_force.nodes.observer_identify import NodeIdentifier
from collab_joint_force.nodes.observer_resolution import BridgeResolution
from collab_joint_force.nodes.runtime import diagnostic_array, LOG_WINDOW, Recurring, run, Throttle
from collab_joint_force.params import Config, NodeParameters
from collab_joint_force.schemas.observer import (build_cycle, build_model, contact_params,
                                                 observer_params, SCHEMA, validate)


class ObserverNode(Node):
    """The observer node; ``node_kwargs`` go to rclpy's Node (context, parameter_overrides)."""

    def __init__(self, node_name: str = 'observer', decode: str = 'cdr',
                 **node_kwargs: Any) -> None:
        if decode not in DECODERS:
            raise ValueError(f'decode must be one of {DECODERS}, got {decode!r}')
        super().__init__(node_name, **node_kwargs)
        self.cyc: Optional[ObserverCycle] = None     # _apply has nothing to apply before it
        self.resolution = BridgeResolution()         # the bridge's, in every check
        self.params = NodeParameters(self, SCHEMA, self.resolution.validator(validate),
                                     self._apply)
        cfg = self.params.values
        self.cyc = build_cycle(cfg, identify=True)
        self.core: MomentumObserver = self.cyc.observer
        self.ident = NodeIdentifier(self, self.cyc, cfg)
        self.matcher = JointMatcher(cfg['joint_names'])
        self._out = JointState()
        self._out.name = list(cfg['joint_names'])
        self._contact_msg = Bool()
        self._bad = Throttle(1.0)
        self._reset_log = Recurring(LOG_WINDOW)   # the first in full, then a summary line
        self._resets = 0
        self._held = 0
        self._received = 0
        self._last_stamp = math.nan
        self._last_note = ''
        self.pub = self.create_publisher(JointState, 'external_torque', qos.CONTROL_PUB)
        self.contact_pub = self.create_publisher(Bool, 'contact', qos.STATE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        # raw: the callback gets the CDR bytes and decodes them itself (cdr.DECODERS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos.CONTROL_SUB, raw=decode == 'cdr')
        self.create_service(Trigger, '~/identify', self.ident.on_identify)
        self.resolution.subscribe(self)
        self.collision = NodeCollision(self, cfg['joint_names'], self.cyc, contact_params(cfg),
                                       raw=decode == 'cdr')
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / cfg['contact_rate'], self._on_state_timer, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    def _apply(self, cfg: Config, changed: Dict[str, Any]) -> None:
        gains = {'Ka', 'Kb', 'K1', 'order'}
        model = {'load_mass', 'ee_payload_mass', 'ee_payload_com'}
        rest = set(changed) - model
        if self.cyc is None:
            return          # start-up: the constructor builds the cycle from these values
        if set(changed) & model:
            self.core.set_model(build_model(cfg))     # bumpless, at the next sample
        if rest and rest <= gains:
            self.core.set_gains(Ka=cfg['Ka'], Kb=cfg['Kb'], K1=cfg['K1'],
                                order=cfg['order'])
        elif rest:
            self.core.reconfigure(observer_params(cfg), contact_params(cfg))
        if rest & {'collision_threshold', 'release_ratio', 'min_duration', 'expected_timeout',
                   'collision_drift_rate'}:
            self.collision.reconfigure(contact_params(cfg), cfg['expected_timeout'],
                                       cfg['collision_drift_rate'])
        self.ident.reconfigure(cfg, changed)

    def _on_joint_state(self, msg: Any) -> None:
        self._received += 1
        try:
            if isinstance(msg, bytes):
                msg = decode_joint_state(msg)
            t, q, qd, tau = joint_state_arrays(msg, self.matcher)
        except MessageError as exc:
            self._reject(str(exc))
            return
        s = self.cyc.sample(t, q, qd, tau)
        if s.status == 'rejected':
            self._reject(s.note)
            return
        if s.status == 'held':
            self._held += 1
            return
        if s.status == 'reset':
            self._resets += 1
            # gated here: an rclpy log call costs 0.3-1.6 ms even when it throttles itself
            first = self._reset_log.occur(time.monotonic())
            if math.isfinite(self._last_stamp):
                self._reset_log.length(abs(t - self._last_stamp))
            if first:
                self.get_logger().warning(f'observer reset: {s.note}')
        self._last_stamp = t
        if s.proposal is not None:        # continuous identification, through the parameters
            self.ident.apply_continuous(s.proposal)
        out = self._out
        stamp, ostamp = msg.header.stamp, out.header.stamp
        ostamp.sec, ostamp.nanosec = stamp.sec, stamp.nanosec
        out.effort = s.r.tolist()
        self.pub.publish(out)
        self.ident.sample(t, q, s.r, s.status)
        if s.contact_changed:
            self._publish_contact()
        self.collision.show(stamp, s.collision, s.link)

    def _reject(self, reason: str) -> None:
        self._last_note = reason
        if self._bad.hit(self.get_clock().now().nanoseconds * 1e-9):
            more = f' ({self._bad.suppressed} more since)' if self._bad.suppressed else ''
            self.get_logger().warning(f'joint_states rejected: {reason}{more}')
            self._bad.suppressed = 0

    def _on_state_timer(self) -> None:
        self._publish_contact()
        self.collision.on_timer()

    def _publish_contact(self) -> None:
        contact = self.cyc.last_contact
        if contact is None:
            return
        self._contact_msg.data = contact
        self.contact_pub.publish(self._contact_msg)

    def _publish_diagnostics(self) -> None:
        folded = self._reset_log.summary(time.monotonic())
        if folded:
            self.get_logger().warning(f'observer resets (sample gaps): {folded}')
        level = 0 if self._bad.count == 0 else 1
        msg = 'ok' if level == 0 else f'rejected inputs: {self._last_note}'
        id_level, id_msg, id_values = self.ident.diagnostics(self.params.values)
        if id_level:
            level, msg = max(level, id_level), id_msg if level == 0 else f'{msg}; {id_msg}'
        c_level, c_msg, c_values = self.collision.diagnostics()
        if c_level:
            level, msg = max(level, c_level), c_msg if level == 0 else f'{msg}; {c_msg}'
        last = self.core.last
        values = {'received': self._received, 'rejected': self._bad.count,
                  'held': self._held, 'resets': self._resets,
                  'longest_reset_gap_s': f'{self._reset_log.longest:.6f}',
                  'last_stamp': f'{self._last_stamp:.6f}',
                  'last_dt': f'{last.dt:.6f}', 'estimate': list(last.r.round(4)),
                  'contact': list(last.contact),
                  'bridge_torque_resolution': f'{self.resolution.value:.4g}',
                  **c_values, **id_values}
        self.diag_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_name()}: observer',
            'collab_joint_force', level, msg, values))


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force observer [--ros-args ...]``."""
    return run(lambda ns: ObserverNode(decode=ns.decode), 'Second-order momentum observer node.',
               argv)


if __name__ == '__main__':
    sys.exit(main())
