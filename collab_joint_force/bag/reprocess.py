"""The offline path: run the algorithm cores over a bag, as fast as the CPU allows.

``reprocess(bag, out_dir, params)`` reads the bag's ``joint_states`` in log-time order, feeds
each message to a chain of *stages* and writes what they emit (plus a copy of the inputs) to a
new bag, with log_time = the input's log_time. Deterministic: no clock is read, no graph.

:class:`ObserverStage` is the live ``observer`` node's message path without the node: the same
schema and validation (``nodes.observer.SCHEMA`` / ``validate``), the same core construction
(``build_model``, ``observer_params``, ``contact_params``), the same
``joint_state_arrays`` -> ``MomentumObserver.step`` -> ``external_torque`` (stamp and names of
the input, ``effort`` = estimate) and ``contact`` (on every change, and every
``1 / contact_rate`` s of bag time, where the node uses a steady timer). Fed the same messages it
gives the live estimate to the last bit.

Adding the impedance controller: write a stage with ``inputs`` (``/external_torque``,
``/desired_force``, ``/reference_position``), ``outputs`` (``/position_command``) and
``process()`` calling the controller core, and register it in :data:`STAGES`; stages run in
the order given, each seeing the messages of the bag *and* the outputs of the stages before it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from . import cdr
from .metadata import qos_dict
from .storage import Bag, BagWriter

Emitted = Tuple[str, int, bytes]          # (topic, log_time [ns], CDR bytes)


def node_config(schema: Sequence[Any], validate: Callable[[Dict[str, Any]], List[str]],
                overrides: Dict[str, Any]) -> Dict[str, Any]:
    """A node's configuration from its schema defaults and ``overrides``; ValueError if bad."""
    from collab_joint_force.params import check_value, defaults
    cfg = defaults(schema)
    specs = {p.name: p for p in schema}
    reasons = []
    for name, value in overrides.items():
        spec = specs.get(name)
        if spec is None:
            reasons.append(f'unknown parameter {name}')
            continue
        if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        reason = check_value(spec, value)
        if reason:
            reasons.append(reason)
        else:
            cfg[name] = list(value) if spec.kind is list else value
    if not reasons:
        reasons = validate(dict(cfg))
    if reasons:
        raise ValueError('; '.join(reasons))
    return cfg


class ObserverStage:
    """The ``observer`` node's message path; ``params`` override its schema defaults.

    Topics are the node's (``joint_states`` in, ``external_torque`` and ``contact`` out) in
    ``namespace`` (``''`` = the root namespace).
    """

    name = 'observer'

    def __init__(self, params: Optional[Dict[str, Any]] = None, namespace: str = '') -> None:
        from collab_joint_force.conversions import JointMatcher
        from collab_joint_force.core.observer import MomentumObserver
        from collab_joint_force.nodes import observer as node
        self.cfg = node_config(node.SCHEMA, node.validate, params or {})
        cfg = self.cfg
        self.core = MomentumObserver(node.build_model(cfg), node.observer_params(cfg),
                                     node.contact_params(cfg))
        self.matcher = JointMatcher(cfg['joint_names'])
        self.names = list(cfg['joint_names'])
        ns = namespace.rstrip('/')
        self.inputs = (f'{ns}/joint_states',)
        self.torque_topic, self.contact_topic = f'{ns}/external_torque', f'{ns}/contact'
        torque_topic, contact_topic = self.torque_topic, self.contact_topic
        control = qos_dict()      # qos.CONTROL_PUB / qos.STATE as discovery reports them
        self.outputs = {torque_topic: ('sensor_msgs/msg/JointState', [control]),
                        contact_topic: ('std_msgs/msg/Bool', [control])}
        self._contact_period = int(1e9 / cfg['contact_rate'])
        self._last_contact: Optional[bool] = None
        self._next_contact = 0
        self.received = self.rejected = self.held = self.resets = 0

    def process(self, topic: str, log_time: int, data: bytes) -> List[Emitted]:
        """One input message -> the messages the live node would publish on receiving it."""
        from collab_joint_force.conversions import joint_state_arrays, MessageError
        self.received += 1
        try:
            msg = cdr.decode_joint_state(data)
        except ValueError:
            msg = self._slow_decode(data)
        try:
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
        contact = bool(res.contact.any())
        if contact != self._last_contact or log_time >= self._next_contact:
            self._last_contact = contact
            self._next_contact = log_time + self._contact_period
            out.append((self.contact_topic, log_time, cdr.encode_bool(contact)))
        return out

    @staticmethod
    def _slow_decode(data: bytes) -> Any:
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState
        return deserialize_message(data, JointState)

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
        return {'received': self.received, 'rejected': self.rejected, 'held': self.held,
                'resets': self.resets}


#: Stage name -> factory(params, namespace). The impedance controller stage goes here (see the
#: module doc).
STAGES: Dict[str, Callable[..., Any]] = {'observer': ObserverStage}


@dataclass
class Report:
    """What a reprocess run did."""

    out_dir: str
    inputs: int = 0
    outputs: Dict[str, int] = field(default_factory=dict)
    bag_duration: float = 0.0        # [s] of log time covered by the inputs
    wall_time: float = 0.0           # [s]
    stages: Dict[str, Dict[str, int]] = field(default_factory=dict)

    @property
    def speed(self) -> float:
        """Multiple of real time (bag duration / wall time)."""
        return self.bag_duration / self.wall_time if self.wall_time > 0 else float('inf')


def reprocess(bag_path: str, out_dir: str, params: Optional[Dict[str, Any]] = None,
              stages: Sequence[str] = ('observer',), copy_inputs: bool = True,
              namespace: str = '') -> Report:
    """Run ``stages`` over ``bag_path`` and write ``out_dir`` (a new bag directory).

    ``params`` apply to every stage (unknown names are rejected by the stage's schema);
    ``namespace`` is the one the live nodes ran in.
    Raises ValueError for bad parameters or an unknown stage, BagError for a bad bag.
    """
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ValueError(f'unknown stage(s) {unknown}: known are {sorted(STAGES)}')
    bag = Bag(bag_path)
    chain = [STAGES[s](params, namespace) for s in stages]
    wanted = sorted({t for st in chain for t in st.inputs if t in bag.topics})
    report = Report(out_dir=out_dir)
    writer = BagWriter(out_dir)
    ids: Dict[str, int] = {}
    if copy_inputs:
        for t in wanted:
            info = bag.topics[t]
            ids[t] = writer.create_topic(t, info.type, info.serialization_format,
                                         info.offered_qos_profiles, info.type_description_hash)
    for st in chain:
        for topic, (type_name, offers) in st.outputs.items():
            ids.setdefault(topic, writer.create_topic(topic, type_name, 'cdr', offers))
    first = last = None
    t0 = time.perf_counter()
    try:
        for m in bag.messages(wanted):
            report.inputs += 1
            first = m.log_time if first is None else first
            last = m.log_time
            if copy_inputs:
                writer.write(ids[m.topic], m.log_time, m.data, m.publish_time)
            pending: List[Emitted] = [(m.topic, m.log_time, m.data)]
            for st in chain:
                produced: List[Emitted] = []
                for topic, log_time, data in pending:
                    if topic in st.inputs:
                        produced += st.process(topic, log_time, data)
                for topic, log_time, data in produced:
                    writer.write(ids[topic], log_time, data)
                    report.outputs[topic] = report.outputs.get(topic, 0) + 1
                pending = pending + produced
    finally:
        writer.close()
    report.wall_time = time.perf_counter() - t0
    report.bag_duration = 0.0 if first is None else (last - first) * 1e-9
    report.stages = {st.name: st.summary() for st in chain}
    return report
