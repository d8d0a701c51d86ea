"""``observer``: joint states in, estimated external torque and contact flags out.

Subscribes ``joint_states`` (sensor_msgs/JointState). Publishes ``external_torque``
(sensor_msgs/JointState: the input's names and stamp, ``effort`` = estimated external torque on
each joint [Nm], the convention franka_ros2 uses), ``contact`` (std_msgs/Bool: any joint in
contact, on every change and at ``contact_rate``), and ``/diagnostics``.

The math is :mod:`collab_joint_force.core.observer` (paper eqs. 3-7); this node only declares
parameters, converts messages and publishes.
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

from collab_joint_force import qos
from collab_joint_force.conversions import (DECODERS, JointMatcher, JointStateEncoder,
                                            MessageError, decode_joint_state,
                                            joint_state_arrays)
from collab_joint_force.core.contact import ContactParams, check_contact_params
from collab_joint_force.core.dynamics import RigidBodyModel, SingleJoint, TwoLinkPlanar
from collab_joint_force.core.observer import MomentumObserver, ObserverParams, check_gains
from collab_joint_force.params import Config, NodeParameters, Param
from collab_joint_force.nodes.runtime import Throttle, diagnostic_array, run

SCHEMA = [
    Param('joint_names', ['joint1'], 'joints to observe, matched by name', read_only=True),
    Param('model', 'single_joint', 'rigid-body model of the links', read_only=True,
          choices=('single_joint', 'two_link')),
    Param('load_mass', 1.5, 'load at the link end (single_joint)', 'kg', 0.0, 100.0,
          read_only=True),
    Param('link_length', 0.25, 'link length (single_joint)', 'm', 0.01, 5.0, read_only=True),
    Param('inertia_extra', 0.0, 'link inertia beside the point load (plus reflected motor '
          'inertia when effort is motor torque)', 'kg m^2', 0.0, 100.0, read_only=True),
    Param('order', 2, 'observer order: 2 = paper eqs. 5-7, 1 = De Luca first order', '', 1, 2),
    Param('Ka', 2000.0, 'second-order gain: wn = sqrt(Ka)', '1/s^2', 1e-3, 1e7),
    Param('Kb', 0.045, 'second-order damping gain: zeta = Kb sqrt(Ka) / 2', 's', 1e-6, 10.0),
    Param('K1', 50.0, 'first-order gain (bandwidth)', '1/s', 1e-3, 1e4),
    Param('collision_threshold', 0.3, 'contact when |estimate| exceeds this', 'Nm', 1e-4, 1e3),
    Param('release_ratio', 0.5, 'contact released below this fraction of the threshold', '',
          0.01, 1.0),
    Param('min_duration', 0.004, 'time above threshold before contact is flagged', 's', 0.0, 1.0),
    Param('friction_compensation', True, 'subtract the friction model from the estimate'),
    Param('friction_coulomb', 0.0, 'Coulomb friction of the model', 'Nm', 0.0, 100.0),
    Param('friction_viscous', 0.0, 'viscous friction of the model', 'Nm s/rad', 0.0, 100.0),
    Param('friction_v_eps', 0.01, 'velocity of the smooth sign tanh(v / v_eps)', 'rad/s',
          1e-6, 10.0),
    Param('bias_time_constant', 0.0, 're-zero the estimate with this time constant while no '
          'contact is flagged (0 = off)', 's', 0.0, 1e4),
    Param('expected_period', 0.002, 'nominal joint_states period, for the gain checks', 's',
          1e-5, 1.0, read_only=True),
    Param('max_gap', 0.05, 'a longer gap between stamps resets the observer', 's', 1e-4, 10.0),
    Param('contact_rate', 10.0, 'steady publishing rate of the contact flag', 'Hz', 0.1, 1000.0,
          read_only=True),
]


def build_model(cfg: Config) -> RigidBodyModel:
    """The rigid-body model named by ``cfg['model']``."""
    if cfg['model'] == 'two_link':
        return TwoLinkPlanar()
    return SingleJoint(mass=cfg['load_mass'], length=cfg['link_length'],
                       inertia_extra=cfg['inertia_extra'])


def observer_params(cfg: Config) -> ObserverParams:
    """Core observer parameters from a node configuration."""
    comp = cfg['friction_compensation']
    return ObserverParams(order=cfg['order'], Ka=cfg['Ka'], Kb=cfg['Kb'], K1=cfg['K1'],
                          dt_nominal=cfg['expected_period'], max_gap=cfg['max_gap'],
                          friction_fc=cfg['friction_coulomb'] if comp else 0.0,
                          friction_fv=cfg['friction_viscous'] if comp else 0.0,
                          friction_v_eps=cfg['friction_v_eps'],
                          bias_time_constant=cfg['bias_time_constant'])


def contact_params(cfg: Config) -> ContactParams:
    """Core detector parameters from a node configuration."""
    return ContactParams(threshold=cfg['collision_threshold'],
                         release_ratio=cfg['release_ratio'], min_duration=cfg['min_duration'])


def validate(cfg: Config) -> List[str]:
    """Whole-configuration check: the core's gain region and detector limits."""
    reasons = check_gains(cfg['Ka'], cfg['Kb'], cfg['K1'], cfg['order'], cfg['expected_period'])
    reasons += check_contact_params(contact_params(cfg))
    if cfg['model'] == 'two_link' and len(cfg['joint_names']) != 2:
        reasons.append('model two_link needs exactly 2 joint_names')
    if cfg['model'] == 'single_joint' and len(cfg['joint_names']) != 1:
        reasons.append('model single_joint needs exactly 1 joint_names entry')
    return reasons


class ObserverNode(Node):
    """The observer node; ``node_kwargs`` go to rclpy's Node (context, parameter_overrides)."""

    def __init__(self, node_name: str = 'observer', decode: str = 'cdr',
                 **node_kwargs: Any) -> None:
        if decode not in DECODERS:
            raise ValueError(f'decode must be one of {DECODERS}, got {decode!r}')
        super().__init__(node_name, **node_kwargs)
        self.core: Optional[MomentumObserver] = None
        self.params = NodeParameters(self, SCHEMA, validate, self._apply)
        cfg = self.params.values
        self.matcher = JointMatcher(cfg['joint_names'])
        self._out = JointState()
        self._out.name = list(cfg['joint_names'])
        self._encoder = JointStateEncoder(cfg['joint_names'], ('effort',))   # 1 us, not 4
        self._contact_msg = Bool()
        self._last_contact: Optional[bool] = None
        self._bad = Throttle(1.0)
        self._reset_log = Throttle(1.0)
        self._resets = 0
        self._held = 0
        self._received = 0
        self._last_stamp = math.nan
        self._last_note = ''
        self.pub = self.create_publisher(JointState, 'external_torque', qos.CONTROL_PUB)
        self.contact_pub = self.create_publisher(Bool, 'contact', qos.STATE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        # raw: the callback gets the CDR bytes and decodes them itself (conversions.DECODERS)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos.CONTROL_SUB, raw=decode == 'cdr')
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / cfg['contact_rate'], self._publish_contact, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    def _apply(self, cfg: Config, changed: Dict[str, Any]) -> None:
        gains = {'Ka', 'Kb', 'K1', 'order'}
        if self.core is not None and set(changed) <= gains:
            self.core.set_gains(Ka=cfg['Ka'], Kb=cfg['Kb'], K1=cfg['K1'],
                                order=cfg['order'])
        elif self.core is not None:
            self.core.reconfigure(observer_params(cfg), contact_params(cfg))
        else:
            self.core = MomentumObserver(build_model(cfg), observer_params(cfg),
                                         contact_params(cfg))

    def _on_joint_state(self, msg: Any) -> None:
        self._received += 1
        try:
            if isinstance(msg, bytes):
                msg = decode_joint_state(msg)
            t, q, qd, tau = joint_state_arrays(msg, self.matcher)
        except MessageError as exc:
            self._reject(str(exc))
            return
        res = self.core.step(t, q, qd, tau)
        if res.status == 'rejected':
            self._reject(res.note)
            return
        if res.status == 'held':
            self._held += 1
            return
        if res.status == 'reset':
            self._resets += 1
            # gated here: an rclpy log call costs 0.3-1.6 ms even when it throttles itself
            if self._reset_log.hit(time.monotonic()):
                self.get_logger().warning(f'observer reset: {res.note}')
        self._last_stamp = t
        out = self._out
        stamp, ostamp = msg.header.stamp, out.header.stamp
        ostamp.sec, ostamp.nanosec = stamp.sec, stamp.nanosec
        out.effort = res.r.tolist()
        self.pub.publish(self._encoder.encode(stamp.sec, stamp.nanosec, effort=out.effort))
        contact = bool(res.contact.any())
        if contact != self._last_contact:
            self._last_contact = contact
            self._publish_contact()

    def _reject(self, reason: str) -> None:
        self._last_note = reason
        if self._bad.hit(self.get_clock().now().nanoseconds * 1e-9):
            more = f' ({self._bad.suppressed} more since)' if self._bad.suppressed else ''
            self.get_logger().warning(f'joint_states rejected: {reason}{more}')
            self._bad.suppressed = 0

    def _publish_contact(self) -> None:
        if self._last_contact is None:
            return
        self._contact_msg.data = self._last_contact
        self.contact_pub.publish(self._contact_msg)

    def _publish_diagnostics(self) -> None:
        level = 0 if self._bad.count == 0 else 1
        msg = 'ok' if level == 0 else f'rejected inputs: {self._last_note}'
        last = self.core.last
        values = {'received': self._received, 'rejected': self._bad.count,
                  'held': self._held, 'resets': self._resets,
                  'last_stamp': f'{self._last_stamp:.6f}',
                  'last_dt': f'{last.dt:.6f}', 'estimate': list(last.r.round(4)),
                  'contact': list(last.contact)}
        self.diag_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_name()}: observer',
            'collab_joint_force', level, msg, values))


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force observer [--ros-args ...]``."""
    return run(lambda ns: ObserverNode(decode=ns.decode), 'Second-order momentum observer node.',
               argv)


if __name__ == '__main__':
    sys.exit(main())
