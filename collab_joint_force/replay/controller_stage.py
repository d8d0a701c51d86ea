"""The ``impedance_controller`` node's message path without the node, for :mod:`.reprocess`.

Same schema and validation (``schemas.impedance_controller.SCHEMA`` / ``validate``), same core
(``schemas.impedance_controller.build_controller``) and the node's rules: each message is
decoded by the node's own decoder (``schemas.impedance_controller.ControllerInputs``) into
:class:`collab_joint_force.core.law.cycle.ControlCycle`, the same object the node uses, whose
input rules (pairing, dt, desired force and reference, the collision reaction, stamp watchdog
and resume) are written out once, in :mod:`collab_joint_force.core.law.cycle`. The observer's
``collision`` named vector goes to ``ControlCycle.collision`` as live (a ``~/reset`` service
call is not in a bag: none is replayed).

The node's clock is the bag's: a message's log_time is its "receive time" (for the age of the
desired force); the node's wall-time watchdog on joint states (off on simulated time) has no
offline counterpart. Outputs: ``position_command`` (Float64MultiArray) and
``impedance_controller/status`` (JointState named vector ``<joint>/<field>`` for
``STATUS_FIELDS``, stamp = the cycle's), one each per cycle or hold, as the node publishes them.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from collab_joint_force import cdr
from collab_joint_force.bag.metadata import qos_dict
from collab_joint_force.core.law.cycle import ControlCycle
from collab_joint_force.params import node_config
from collab_joint_force.schemas.impedance_controller import (build_controller, ControllerInputs,
                                                             reaction_config, SCHEMA,
                                                             STATUS_FIELDS, validate)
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
        self.cfg = cfg = node_config(SCHEMA, validate, params or {})
        names = list(cfg['joint_names'])
        self.n = len(names)
        self.core = build_controller(cfg)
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
        self._stamp = (0, 0)
        self._now = 0.0
        self._out: List[Emitted] = []
        self._log_time = 0
        self.received = self.rejected = 0
        self.cyc = ControlCycle(self.core, self.n, cfg, reaction_config(cfg), lambda: self._now,
                                self._publish, self._count_reject)
        inputs = ControllerInputs(self.cyc, names, self._count_reject)
        self._handlers = {'joint_states': inputs.joint_state, 'external_torque': inputs.estimate,
                          'contact': inputs.contact, 'desired_force': inputs.desired_force,
                          'reference_position': inputs.reference,
                          'collision': inputs.collision}

    # ---------------------------------------------------------------- inputs
    def process(self, topic: str, log_time: int, data: bytes) -> List[Emitted]:
        """One input message -> the messages the live node would publish on receiving it."""
        self.received += 1
        self._now = log_time * 1e-9
        self._log_time = log_time
        self._out = []
        self._handlers[self.topics[topic]](data)
        return self._out

    def _count_reject(self, reason: str) -> None:
        self.rejected += 1

    # ---------------------------------------------------------------- outputs
    def _publish(self, q_cmd: np.ndarray, status: Any, key: Optional[int]) -> None:
        when = self._log_time
        self._out.append((self.cmd_topic, when, cdr.encode_float64_array(q_cmd.tolist())))
        if key is not None:
            self._stamp = divmod(key, 1_000_000_000)
        table = self.cyc.status_table(status)
        self._out.append((self.status_topic, when,
                          cdr.encode_joint_state(self._stamp, self.status_names,
                                                 position=table.tolist())))

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
        return {'received': self.received, 'cycles': self.cyc.cycles, 'holds': self.cyc.holds,
                'rejected': self.rejected}
