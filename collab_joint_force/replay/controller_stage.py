"""The ``impedance_controller`` node's message path without the node, for :mod:`.reprocess`.

Same schema and validation (``schemas.impedance_controller.SCHEMA`` / ``validate``), same core
(``ImpedanceController(law_config(cfg), n, link_length, surface_side)``) and the node's rules.

The input rules (pairing, dt, desired force and reference, the collision reaction, stamp
watchdog and resume) are :class:`collab_joint_force.core.law.cycle.ControlCycle`, the same object
the node uses, and are written out once, in :mod:`collab_joint_force.core.law.cycle`. Here the
observer's ``collision`` named vector goes to ``ControlCycle.collision`` as live (a
``~/reset`` service call is not in a bag: none is replayed).

The node's clock is the bag's: a message's log_time is its "receive time" (for the age of the
desired force); the node's wall-time watchdog on joint states (off on simulated time) has no
offline counterpart. Outputs: ``position_command`` (Float64MultiArray) and
``impedance_controller/status`` (JointState named vector ``<joint>/<field>`` for
``STATUS_FIELDS``, stamp = the cycle's), one each per cycle or hold, as the node publishes them.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from collab_joint_force.core.law.cycle import ControlCycle, status_table
from collab_joint_force.cdr import decode_joint_state
from collab_joint_force.params import node_config
from collab_joint_force.schemas.impedance_controller import (law_config, SCHEMA, STATUS_FIELDS,
                                                             validate)

from collab_joint_force import cdr
from collab_joint_force.bag.metadata import qos_dict
from .stage_base import Emitted


class ControllerStage:
    """The controller node's message path; ``params`` override its schema defaults."""

    name = 'controller'
    node = 'impedance_controller'

    @staticmethod
    def schema() -> Sequence[Any]:
        """The node's parameter schema."""
        return SCHEMA

    def __init__(self, params: Optional[Dict[str, Any]] = None, namespace: str = '') -> None:
        from collab_joint_force.conversions import JointMatcher
        from collab_joint_force.core.law.controller import ImpedanceController
        self.cfg = cfg = node_config(SCHEMA, validate, params or {})
        names = list(cfg['joint_names'])
        self.n = len(names)
        self.core = ImpedanceController(law_config(cfg), self.n, cfg['link_length'],
                                        cfg['surface_side'])
        self.matcher = JointMatcher(names)
        self.et_matcher = JointMatcher(names)
        ns = namespace.rstrip('/')
        kinds = ('joint_states', 'external_torque', 'contact', 'desired_force',
                 'reference_position', 'collision')
        self.topics = {f'{ns}/{t}': t for t in kinds}
        self.inputs = tuple(self.topics)
        self.cmd_topic = f'{ns}/position_command'
        self.status_topic = f'{ns}/{self.node}/status'
        offer = qos_dict()        # qos.CONTROL_PUB / qos.STATE as discovery reports them
        self.outputs = {self.cmd_topic: ('std_msgs/msg/Float64MultiArray', [offer]),
                        self.status_topic: ('sensor_msgs/msg/JointState', [offer])}
        self.status_names = [f'{j}/{f}' for j in names for f in STATUS_FIELDS]
        self._handlers = {'joint_states': self._on_joint_state,
                          'external_torque': self._on_estimate, 'contact': self._on_contact,
                          'desired_force': self._on_desired_force,
                          'reference_position': self._on_reference,
                          'collision': self._on_collision}
        self.joints = names
        self._stamp = (0, 0)
        self._now = 0.0
        self._out: List[Emitted] = []
        self._log_time = 0
        self.received = self.rejected = 0
        self.cyc = ControlCycle(self.core, self.n, cfg, lambda: self._now, self._publish,
                                self._count_reject)

    # ---------------------------------------------------------------- inputs
    def process(self, topic: str, log_time: int, data: bytes) -> List[Emitted]:
        """One input message -> the messages the live node would publish on receiving it."""
        self.received += 1
        self._now = log_time * 1e-9
        self._log_time = log_time
        self._out = []
        self._handlers[self.topics[topic]](data)
        return self._out

    def _on_joint_state(self, data: bytes) -> None:
        from collab_joint_force.conversions import joint_state_arrays, MessageError, stamp_key
        try:
            msg = decode_joint_state(data)
            t, q, qd, eff = joint_state_arrays(msg, self.matcher, need=('position',))
        except MessageError:
            self.rejected += 1
            return
        # issue 24: the joint torque judges a hold on a stale estimate (None: not measured)
        self.cyc.joint_state(stamp_key(msg.header.stamp), t, q, qd,
                             eff if len(msg.effort) else None)

    def _on_estimate(self, data: bytes) -> None:
        from collab_joint_force.conversions import estimate_array, MessageError, stamp_key
        try:
            msg = decode_joint_state(data)
            tau = estimate_array(msg, self.et_matcher)
        except MessageError:
            self.rejected += 1
            return
        self.cyc.estimate(stamp_key(msg.header.stamp), tau)

    def _on_contact(self, data: bytes) -> None:
        try:
            contact = cdr.decode_bool(data)
        except ValueError:
            self.rejected += 1
            return
        self.cyc.contact(contact)

    def _array(self, data: bytes, what: str) -> Optional[np.ndarray]:
        from collab_joint_force.conversions import float_array, MessageError
        try:
            return float_array(cdr.decode_float64_array(data), self.n, what)
        except (ValueError, MessageError):
            self.rejected += 1
            return None

    def _on_desired_force(self, data: bytes) -> None:
        fd = self._array(data, 'desired_force')
        if fd is not None:
            self.cyc.desired_force(fd)

    def _on_reference(self, data: bytes) -> None:
        q = self._array(data, 'reference_position')
        if q is not None:
            self.cyc.reference(q)

    def _on_collision(self, data: bytes) -> None:
        from collab_joint_force.conversions import collision_arrays, MessageError, stamp_key
        try:
            msg = decode_joint_state(data)
            active, residual = collision_arrays(msg, self.joints)
        except MessageError:
            self.rejected += 1
            return
        self.cyc.collision(stamp_key(msg.header.stamp), active, residual)

    def _count_reject(self, reason: str) -> None:
        self.rejected += 1

    # ---------------------------------------------------------------- outputs
    def _publish(self, q_cmd: np.ndarray, status: Any, key: Optional[int]) -> None:
        when = self._log_time
        self._out.append((self.cmd_topic, when, cdr.encode_float64_array(q_cmd.tolist())))
        if key is not None:
            self._stamp = divmod(key, 1_000_000_000)
        table = status_table(status, bool(self.cyc.stale), self.n, self.cyc.reactions)
        self._out.append((self.status_topic, when,
                          cdr.encode_joint_state(self._stamp, self.status_names,
                                                 position=table.tolist())))

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
        return {'received': self.received, 'cycles': self.cyc.cycles, 'holds': self.cyc.holds,
                'rejected': self.rejected}
