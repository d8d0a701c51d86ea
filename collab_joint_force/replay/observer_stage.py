"""The ``observer`` stage of the offline path (:mod:`.reprocess`).

:class:`ObserverStage` is the live ``observer`` node's message path without the node: the same
schema and validation (``schemas.observer.SCHEMA`` / ``validate``), the same cycle
(:func:`~collab_joint_force.schemas.observer.build_cycle`: the observer, the contact flag and
the collision detector, without the identification, whose only output is the node's parameters)
and the same messages: ``joint_states`` -> ``joint_state_arrays`` ->
:meth:`~collab_joint_force.core.observer.cycle.ObserverCycle.sample` -> ``external_torque``
(stamp of the input, the configured names, ``effort`` = estimate), ``contact`` (on every
change and every ``1 / contact_rate`` s of bag time) and ``collision`` (the node's named
vector, on every change and every ``1 / contact_rate`` s of bag time while any joint is
active); ``expected_torque`` (the controller's, from the bag) -> ``expected_array`` ->
:meth:`~collab_joint_force.core.observer.cycle.ObserverCycle.expect`, stamp
``stamp_key * 1e-9`` as the node takes it. :meth:`ObserverStage.process_rows` does the same for
a run of messages: one numpy decode of the joint states per layout
(:func:`.cdr.decode_joint_states`, with the checks of ``joint_state_arrays``), the cycle sample
by sample in the run's order, one :func:`.cdr.encode_joint_states` for the estimates.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.cdr import decode_joint_state
from collab_joint_force.core.observer.cycle import ObserverSample
from collab_joint_force.params import node_config
from collab_joint_force.schemas.observer import (build_cycle, collision_names,
                                                 collision_values, contact_params, SCHEMA,
                                                 thresholds, validate)

from collab_joint_force import cdr
from .batch import Rows
from collab_joint_force.bag.metadata import qos_dict
from .stage_base import Emitted


def _limits() -> np.ndarray:
    from collab_joint_force.conversions import ABSURD
    return np.array([ABSURD['position'], ABSURD['velocity'], ABSURD['effort']])[:, None, None]


class ObserverStage:
    """The ``observer`` node's message path; ``params`` override its schema defaults.

    Topics are the node's (``joint_states`` and ``expected_torque`` in, ``external_torque``,
    ``contact`` and ``collision`` out) in ``namespace`` (``''`` = the root namespace); the
    node's steady ``contact_rate`` timer is bag time here (see the module doc).
    """

    name = 'observer'
    node = 'observer'

    @staticmethod
    def schema() -> Sequence[Any]:
        """The node's parameter schema."""
        return SCHEMA

    def __init__(self, params: Optional[Dict[str, Any]] = None, namespace: str = '') -> None:
        from collab_joint_force.conversions import JointMatcher
        self.cfg = node_config(SCHEMA, validate, params or {})
        cfg = self.cfg
        self.cyc = build_cycle(cfg)
        self.core = self.cyc.observer
        self.matcher = JointMatcher(cfg['joint_names'])
        self.expected_matcher = JointMatcher(cfg['joint_names'])
        self.names = list(cfg['joint_names'])
        ns = namespace.rstrip('/')
        self.state_topic, self.expected_topic = f'{ns}/joint_states', f'{ns}/expected_torque'
        self.inputs = (self.state_topic, self.expected_topic)
        self.torque_topic, self.contact_topic = f'{ns}/external_torque', f'{ns}/contact'
        self.collision_topic = f'{ns}/collision'
        control = qos_dict()      # qos.CONTROL_PUB / qos.STATE as discovery reports them
        self.outputs = {self.torque_topic: ('sensor_msgs/msg/JointState', [control]),
                        self.contact_topic: ('std_msgs/msg/Bool', [control]),
                        self.collision_topic: ('sensor_msgs/msg/JointState', [control])}
        self._period = int(1e9 / cfg['contact_rate'])
        self._next_contact = 0
        self._next_collision = 0
        self._link = 0      # the link last named (an arm's collision; issue 26)
        self._collision_names = collision_names(self.names)
        self._threshold = thresholds(contact_params(cfg), len(self.names))
        self.received = self.rejected = self.held = self.resets = 0
        self.expectations = self.expected_rejected = 0

    # ------------------------------------------------------------------ one message
    def process(self, topic: str, log_time: int, data: bytes) -> List[Emitted]:
        """One input message -> the messages the live node would publish on receiving it."""
        from collab_joint_force.conversions import joint_state_arrays, MessageError
        if topic == self.expected_topic:
            self._expect(data)
            return []
        self.received += 1
        try:
            msg = decode_joint_state(data)
            t, q, qd, tau = joint_state_arrays(msg, self.matcher)
        except MessageError:
            self.rejected += 1
            return []
        s = self._sample(t, q, qd, tau)
        if s is None:
            return []
        st = msg.header.stamp
        stamp = (st.sec, st.nanosec)
        out = [(self.torque_topic, log_time,
                cdr.encode_joint_state(stamp, self.names, effort=s.r.tolist()))]
        contact, collision = self._due(s, log_time)
        if contact:
            out.append((self.contact_topic, log_time, cdr.encode_bool(s.contact)))
        if collision:
            out.append((self.collision_topic, log_time, self._collision_message(stamp, s)))
        return out

    def _expect(self, data: bytes) -> None:
        """``expected_torque`` -> the cycle, as the node's subscription takes it."""
        from collab_joint_force.conversions import expected_array, MessageError, stamp_key
        try:
            msg = decode_joint_state(data)
            e = expected_array(msg, self.expected_matcher)
        except MessageError:
            self.expected_rejected += 1
            return
        self.expectations += 1
        self.cyc.expect(stamp_key(msg.header.stamp) * 1e-9, e)

    def _sample(self, t: float, q: np.ndarray, qd: np.ndarray,
                tau: np.ndarray) -> Optional[ObserverSample]:
        """The cycle on one decoded joint state; None (counted) when it gives no estimate."""
        s = self.cyc.sample(t, q, qd, tau)
        if s.status == 'rejected':
            self.rejected += 1
            return None
        if s.status == 'held':
            self.held += 1
            return None
        self.resets += s.status == 'reset'
        return s

    def _due(self, s: ObserverSample, log_time: int) -> Tuple[bool, bool]:
        """Whether ``contact`` / ``collision`` go out after this estimate: on a change (of the
        link named too), and every ``1 / contact_rate`` s of bag time (``collision``: while any
        joint is active)."""
        contact = s.contact_changed or log_time >= self._next_contact
        if contact:
            self._next_contact = log_time + self._period
        res = s.collision
        collision = res.changed or s.link != self._link or (
            log_time >= self._next_collision and bool(res.active.any()))
        self._link = s.link
        if collision:
            self._next_collision = log_time + self._period
        return contact, collision

    def _collision_message(self, stamp: Tuple[int, int], s: ObserverSample) -> bytes:
        return cdr.encode_joint_state(stamp, self._collision_names,
                                      position=collision_values(s.collision, self._threshold,
                                                                s.link))

    # ------------------------------------------------------------------ a run
    def _decode_rows(self, rows: Rows) -> Tuple[np.ndarray, ...]:
        """``joint_state_arrays`` of every row: (valid, t, q, qd, tau, sec, nanosec)."""
        from collab_joint_force.conversions import joint_state_arrays, MessageError
        k, n = len(rows), len(self.names)
        valid = np.zeros(k, dtype=bool)
        t = np.zeros(k)
        arrays = np.zeros((3, k, n))
        sec = np.zeros(k, dtype=np.int64)
        nsec = np.zeros(k, dtype=np.int64)
        slow = np.ones(k, dtype=bool)
        lengths = rows.lengths()
        datas = rows.data
        for width in np.unique(lengths).tolist():
            idx = np.flatnonzero(lengths == width)
            layout = cdr.joint_state_layout(datas[idx[0]])
            if layout is None:
                continue
            match, s, ns, cols = cdr.decode_joint_states(rows.matrix(idx, width), layout)
            idx, s, ns = idx[match], s[match], ns[match]
            slow[idx] = False
            try:
                where = self.matcher.index(layout.names)
            except MessageError:
                continue                            # names misfit: every row rejected
            m = len(layout.names)
            if any(c.shape[1] != m for c in cols):
                continue                            # a field missing or of the wrong size
            a = np.stack([c[match] for c in cols])
            tt = s.astype(float) + ns.astype(float) * 1e-9
            ok = (tt > 0.0) & (np.abs(a) <= _limits()).all(axis=(0, 2))
            if not self.matcher.identity:
                a = a[:, :, where]
            idx = idx[ok]
            valid[idx], t[idx], sec[idx], nsec[idx] = True, tt[ok], s[ok], ns[ok]
            arrays[:, idx] = a[:, ok]
        for i in np.flatnonzero(slow).tolist():
            try:
                msg = decode_joint_state(datas[i])
                t[i], q, qd, tau = joint_state_arrays(msg, self.matcher)
            except MessageError:
                continue
            valid[i] = True
            arrays[:, i] = (q, qd, tau)
            sec[i], nsec[i] = msg.header.stamp.sec, msg.header.stamp.nanosec
        return valid, t, arrays[0], arrays[1], arrays[2], sec, nsec

    def process_rows(self, rows: Rows) -> Rows:
        """A run of inputs -> what :meth:`process` would emit for each, in order."""
        states = [i for i, t in enumerate(rows.topic) if t == self.state_topic]
        sub = rows if len(states) == len(rows) else rows.take(states)
        valid, t, q, qd, tau, sec, nsec = self._decode_rows(sub)
        self.received += len(states)
        self.rejected += int(len(states) - np.count_nonzero(valid))
        valid_l, datas = valid.tolist(), rows.data
        src: List[int] = []              # per estimate: its joint state's index in ``sub``
        samples: List[ObserverSample] = []
        k = 0
        for i, topic in enumerate(rows.topic):
            if topic != self.state_topic:
                self._expect(datas[i])
                continue
            if valid_l[k]:
                s = self._sample(t[k], q[k], qd[k], tau[k])
                if s is not None:
                    src.append(k)
                    samples.append(s)
            k += 1
        return self._emit_rows(sub, src, samples, sec, nsec)

    def _emit_rows(self, sub: Rows, src: List[int], samples: List[ObserverSample],
                   sec: np.ndarray, nsec: np.ndarray) -> Rows:
        """The estimates of ``samples`` (one encode), with their contact and collision
        messages after them (``origin`` order)."""
        n = len(self.names)
        r = np.array([s.r for s in samples]).reshape(len(samples), n)
        torques = cdr.encode_joint_states(sec[src], nsec[src], self.names, effort=r)
        whens = [sub.log_time[i] for i in src]
        origins = [sub.origin[i] for i in src]
        parts = [Rows([self.torque_topic] * len(whens), whens, list(whens), origins, torques)]
        extra = Rows.empty()
        bools = {True: cdr.encode_bool(True), False: cdr.encode_bool(False)}
        collisions = Rows.empty()
        for p, s in enumerate(samples):
            contact, collision = self._due(s, whens[p])
            if contact:
                _append(extra, self.contact_topic, whens[p], origins[p], bools[s.contact])
            if collision:
                stamp = (int(sec[src[p]]), int(nsec[src[p]]))
                _append(collisions, self.collision_topic, whens[p], origins[p],
                        self._collision_message(stamp, s))
        parts += [x for x in (extra, collisions) if len(x)]
        return Rows.concat(parts).by_origin() if len(parts) > 1 else parts[0]

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
        return {'received': self.received, 'rejected': self.rejected, 'held': self.held,
                'resets': self.resets, 'expectations': self.expectations,
                'expected_rejected': self.expected_rejected}


def _append(rows: Rows, topic: str, when: int, origin: int, data: bytes) -> None:
    rows.topic.append(topic)
    rows.log_time.append(when)
    rows.publish_time.append(when)
    rows.origin.append(origin)
    rows.data.append(data)
