"""The ``impedance_controller`` node's message path without the node, for :mod:`.reprocess`.

Same schema and validation (``nodes.impedance_controller.SCHEMA`` / ``validate``), same core
(``ImpedanceController(law_config(cfg), n, link_length, surface_side)``) and the node's rules:

* one cycle per (``joint_states``, ``external_torque``) pair with the same stamp, taken when the
  second of the two arrives (the last 8 of each are kept); a stamp not after the previous
  cycle's is dropped; the first joint state resets the core and is the reference until a
  ``reference_position`` arrives; the first cycle (dt = 0) repeats the reset command;
* ``dt`` = stamp difference; ``contact`` = the latest ``contact`` flag on every joint;
  ``desired_force`` = the latest accepted one (negative: refused; above ``fd_max``: clamped),
  replaced by zero once older than ``desired_force_timeout``; ``reference_position`` = the
  latest, clipped to [q_min, q_max];
* stamp watchdog: a joint state more than ``watchdog_timeout`` after the newest estimate holds
  the command (``core.hold``) until the inputs are back and ``resume_settle`` has passed.

The node's clock is the bag's: a message's log_time is its "receive time" (for the age of the
desired force); the node's wall-time watchdog on joint states (off on simulated time) has no
offline counterpart. Outputs: ``position_command`` (Float64MultiArray) and
``impedance_controller/status`` (JointState named vector ``<joint>/<field>`` for
``STATUS_FIELDS``, stamp = the cycle's), one each per cycle or hold, as the node publishes them.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from . import cdr
from .metadata import qos_dict
from .stages import decode_js, Emitted, node_config


class ControllerStage:
    """The controller node's message path; ``params`` override its schema defaults."""

    name = 'controller'
    node = 'impedance_controller'

    @staticmethod
    def schema() -> Sequence[Any]:
        """The node's parameter schema."""
        from collab_joint_force.nodes import impedance_controller as node
        return node.SCHEMA

    def __init__(self, params: Optional[Dict[str, Any]] = None, namespace: str = '') -> None:
        from collab_joint_force.conversions import JointMatcher
        from collab_joint_force.core.impedance import ImpedanceController
        from collab_joint_force.nodes import impedance_controller as node
        self.cfg = cfg = node_config(node.SCHEMA, node.validate, params or {})
        names = list(cfg['joint_names'])
        self.n = len(names)
        self.core = ImpedanceController(node.law_config(cfg), self.n, cfg['link_length'],
                                        cfg['surface_side'])
        self.matcher = JointMatcher(names)
        self.et_matcher = JointMatcher(names)
        ns = namespace.rstrip('/')
        kinds = ('joint_states', 'external_torque', 'contact', 'desired_force',
                 'reference_position')
        self.topics = {f'{ns}/{t}': t for t in kinds}
        self.inputs = tuple(self.topics)
        self.cmd_topic = f'{ns}/position_command'
        self.status_topic = f'{ns}/{self.node}/status'
        offer = qos_dict()        # qos.CONTROL_PUB / qos.STATE as discovery reports them
        self.outputs = {self.cmd_topic: ('std_msgs/msg/Float64MultiArray', [offer]),
                        self.status_topic: ('sensor_msgs/msg/JointState', [offer])}
        self.status_names = [f'{j}/{f}' for j in names for f in node.STATUS_FIELDS]
        self._handlers = {'joint_states': self._on_joint_state,
                          'external_torque': self._on_estimate, 'contact': self._on_contact,
                          'desired_force': self._on_desired_force,
                          'reference_position': self._on_reference}
        self._js: Dict[int, tuple] = {}
        self._et: Dict[int, np.ndarray] = {}
        self._et_last_ns = -1
        self._t_prev: Optional[float] = None
        self._q_ref: Optional[np.ndarray] = None
        self._fd = np.zeros(self.n)
        self._fd_time = -math.inf
        self._contact_flags = np.zeros(self.n, dtype=bool)
        self._stale = ''
        self._resume_ns: Optional[int] = None
        self._stamp = (0, 0)
        self._now = 0.0
        self._out: List[Emitted] = []
        self._log_time = 0
        self.received = self.cycles = self.holds = self.rejected = 0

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
        from collab_joint_force.conversions import joint_state_arrays, MessageError
        try:
            msg = decode_js(data)
            t, q, qd, _ = joint_state_arrays(msg, self.matcher, need=('position',))
        except MessageError:
            self.rejected += 1
            return
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self._q_ref is None:
            self._q_ref = q.copy()
            self.core.reset(q)
        self._js[key] = (t, q, qd)
        if len(self._js) > 8:
            del self._js[next(iter(self._js))]
        if key in self._et:
            self._cycle(key)
        elif self._et_last_ns >= 0 and key - self._et_last_ns > \
                self.cfg['watchdog_timeout'] * 1e9:
            self._hold(key, 'external_torque stale')

    def _on_estimate(self, data: bytes) -> None:
        from collab_joint_force.conversions import MessageError
        try:
            msg = decode_js(data)
            names, effort = msg.name, msg.effort
            idx = self.et_matcher.index(names)
            if len(effort) != len(names):
                raise MessageError(f'{len(effort)} efforts for {len(names)} names')
            tau = np.array(effort, dtype=float)
            if not self.et_matcher.identity:
                tau = tau[idx]
            if not np.isfinite(tau).all():
                raise MessageError(f'non-finite estimate {tau.tolist()}')
        except MessageError:
            self.rejected += 1
            return
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._et_last_ns = max(self._et_last_ns, key)
        self._et[key] = tau
        if len(self._et) > 8:
            del self._et[next(iter(self._et))]
        if key in self._js:
            self._cycle(key)

    def _on_contact(self, data: bytes) -> None:
        try:
            contact = cdr.decode_bool(data)
        except ValueError:
            self.rejected += 1
            return
        self._contact_flags = np.full(self.n, contact)

    def _array(self, data: bytes, what: str) -> Optional[np.ndarray]:
        from collab_joint_force.conversions import float_array, MessageError
        try:
            return float_array(cdr.decode_float64_array(data), self.n, what)
        except (ValueError, MessageError):
            self.rejected += 1
            return None

    def _on_desired_force(self, data: bytes) -> None:
        fd = self._array(data, 'desired_force')
        if fd is None:
            return
        if np.any(fd < 0.0):
            self.rejected += 1
            return
        fd_max = self.cfg['fd_max']
        if np.any(fd > fd_max):
            self.rejected += 1
            fd = np.minimum(fd, fd_max)
        self._fd = fd
        self._fd_time = self._now

    def _on_reference(self, data: bytes) -> None:
        q = self._array(data, 'reference_position')
        if q is None:
            return
        lo, hi = self.cfg['q_min'], self.cfg['q_max']
        if np.any(q < lo) or np.any(q > hi):
            self.rejected += 1
            q = np.clip(q, lo, hi)
        self._q_ref = q

    # ---------------------------------------------------------------- the cycle
    def _cycle(self, key: int) -> None:
        t, q, qd = self._js.pop(key)
        tau = self._et.pop(key)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        if self._t_prev is not None and dt <= 0.0:
            return
        self._t_prev = t
        fd = self._fd
        if self._now - self._fd_time > self.cfg['desired_force_timeout']:
            fd = np.zeros(self.n)
        if self._stale:
            if self._resume_ns is None:
                self._resume_ns = key + int(self.cfg['resume_settle'] * 1e9)
            if key < self._resume_ns:
                self._hold(key, self._stale)
                return
            self._stale = ''
            self._resume_ns = None
        if dt <= 0.0:
            q_cmd = self.core.q_out.copy()
            status = self.core.last_status
        else:
            q_cmd, status = self.core.step(dt, q, qd, tau, self._contact_flags, fd,
                                           self._q_ref)
        self.cycles += 1
        self._publish(q_cmd, status, key)

    def _hold(self, key: Optional[int], reason: str) -> None:
        if reason != self._stale:
            self._resume_ns = None
        self._stale = reason
        self.holds += 1
        q_cmd, status = self.core.hold(reason)
        self._publish(q_cmd, status, key)

    def _publish(self, q_cmd: np.ndarray, status: Any, key: Optional[int]) -> None:
        when = self._log_time
        self._out.append((self.cmd_topic, when, cdr.encode_float64_array(q_cmd.tolist())))
        if key is not None:
            self._stamp = divmod(key, 1_000_000_000)
        stale = np.full(self.n, 1.0 if self._stale else 0.0)
        rows = [status.phase, status.ef, status.fd_eff, status.force, status.k_env,
                status.damping, status.phi, status.clamped, status.held, stale]
        try:
            table = np.array(rows, dtype=float).T
        except ValueError:
            table = np.column_stack([np.asarray(r, dtype=float) for r in rows])
        self._out.append((self.status_topic, when,
                          cdr.encode_joint_state(self._stamp, self.status_names,
                                                 position=table.ravel().tolist())))

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
        return {'received': self.received, 'cycles': self.cycles, 'holds': self.holds,
                'rejected': self.rejected}
