"""The ``observer`` stage of the offline path (:mod:`.reprocess`).

:class:`ObserverStage` is the live ``observer`` node's message path without the node: the same
schema and validation (``schemas.observer.SCHEMA`` / ``validate``), the same core construction
(``build_model``, ``observer_params``, ``contact_params``), the same
``joint_state_arrays`` -> ``MomentumObserver.step`` -> ``external_torque`` (stamp of the input,
the configured names, ``effort`` = estimate) and ``contact``. :meth:`ObserverStage.process_rows`
does the same for a run of messages: one numpy decode per layout
(:func:`.cdr.decode_joint_states`, with the checks of ``joint_state_arrays``), one
:meth:`~collab_joint_force.core.observer.momentum.MomentumObserver.run` (bit-identical to
``step``), one
:func:`.cdr.encode_joint_states`.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.cdr import decode_joint_state
from collab_joint_force.params import node_config
from collab_joint_force.schemas.observer import (build_model, contact_params, observer_params,
                                                 SCHEMA, validate)

from collab_joint_force import cdr
from .batch import Rows
from collab_joint_force.bag.metadata import qos_dict
from .stage_base import Emitted


def _limits() -> np.ndarray:
    from collab_joint_force.conversions import ABSURD
    return np.array([ABSURD['position'], ABSURD['velocity'], ABSURD['effort']])[:, None, None]


class ObserverStage:
    """The ``observer`` node's message path; ``params`` override its schema defaults.

    Topics are the node's (``joint_states`` in, ``external_torque`` and ``contact`` out) in
    ``namespace`` (``''`` = the root namespace); ``contact`` is published on every change and
    every ``1 / contact_rate`` s of bag time (the node uses a steady timer).
    """

    name = 'observer'
    node = 'observer'

    @staticmethod
    def schema() -> Sequence[Any]:
        """The node's parameter schema."""
        return SCHEMA

    def __init__(self, params: Optional[Dict[str, Any]] = None, namespace: str = '') -> None:
        from collab_joint_force.conversions import JointMatcher
        from collab_joint_force.core.observer.momentum import MomentumObserver
        self.cfg = node_config(SCHEMA, validate, params or {})
        cfg = self.cfg
        self.core = MomentumObserver(build_model(cfg), observer_params(cfg), contact_params(cfg))
        self.matcher = JointMatcher(cfg['joint_names'])
        self.names = list(cfg['joint_names'])
        ns = namespace.rstrip('/')
        self.inputs = (f'{ns}/joint_states',)
        self.torque_topic, self.contact_topic = f'{ns}/external_torque', f'{ns}/contact'
        control = qos_dict()      # qos.CONTROL_PUB / qos.STATE as discovery reports them
        self.outputs = {self.torque_topic: ('sensor_msgs/msg/JointState', [control]),
                        self.contact_topic: ('std_msgs/msg/Bool', [control])}
        self._contact_period = int(1e9 / cfg['contact_rate'])
        self._last_contact: Optional[bool] = None
        self._next_contact = 0
        self.received = self.rejected = self.held = self.resets = 0

    # ------------------------------------------------------------------ one message
    def process(self, topic: str, log_time: int, data: bytes) -> List[Emitted]:
        """One input message -> the messages the live node would publish on receiving it."""
        from collab_joint_force.conversions import joint_state_arrays, MessageError
        self.received += 1
        try:
            msg = decode_joint_state(data)
            t, q, qd, tau = joint_state_arrays(msg, self.matcher)
        except MessageError:
            self.rejected += 1
            return []
        res = self.core.step(t, q, qd, tau)
        if res.status == 'rejected':
            self.rejected += 1
            return []
        if res.status == 'held':
            self.held += 1
            return []
        self.resets += res.status == 'reset'
        stamp = msg.header.stamp
        out = [(self.torque_topic, log_time,
                cdr.encode_joint_state((stamp.sec, stamp.nanosec), self.names,
                                       effort=res.r.tolist()))]
        if self._contact_due(bool(res.contact.any()), log_time):
            out.append((self.contact_topic, log_time, cdr.encode_bool(self._last_contact)))
        return out

    def _contact_due(self, contact: bool, log_time: int) -> bool:
        if contact != self._last_contact or log_time >= self._next_contact:
            self._last_contact = contact
            self._next_contact = log_time + self._contact_period
            return True
        return False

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
        """A run of joint states -> what :meth:`process` would emit for each, in order."""
        from collab_joint_force.core.observer.batch import HELD, REJECTED, RESET
        valid, t, q, qd, tau, sec, nsec = self._decode_rows(rows)
        self.received += len(rows)
        self.rejected += int(len(rows) - np.count_nonzero(valid))
        vi = np.flatnonzero(valid)
        res = self.core.run(t[vi], q[vi], qd[vi], tau[vi])
        codes = res.status
        self.rejected += int(np.count_nonzero(codes == REJECTED))
        self.held += int(np.count_nonzero(codes == HELD))
        self.resets += int(np.count_nonzero(codes == RESET))
        emit = codes < HELD                         # init, ok, reset
        src = vi[emit]
        torques = cdr.encode_joint_states(sec[src], nsec[src], self.names, effort=res.r[emit])
        flags = res.contact[emit].any(axis=1).tolist()
        log_times, origins = rows.log_time, rows.origin
        src_list = src.tolist()
        whens = [log_times[i] for i in src_list]
        after = []                       # positions followed by a contact message
        last, due, period = self._last_contact, self._next_contact, self._contact_period
        for p, (flag, when) in enumerate(zip(flags, whens)):
            if flag != last or when >= due:
                last, due = flag, when + period
                after.append(p)
        self._last_contact, self._next_contact = last, due
        out = Rows([self.torque_topic] * len(whens), whens, list(whens),
                   [origins[i] for i in src_list], torques)
        if after:
            bools = {True: cdr.encode_bool(True), False: cdr.encode_bool(False)}
            extra = Rows([self.contact_topic] * len(after), [whens[p] for p in after],
                         [whens[p] for p in after], [out.origin[p] for p in after],
                         [bools[flags[p]] for p in after])
            out = Rows.concat([out, extra]).by_origin()
        return out

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
        return {'received': self.received, 'rejected': self.rejected, 'held': self.held,
                'resets': self.resets}
