"""What the offline stages (:mod:`.observer_stage`, :mod:`.controller_stage`) share: the stage
interface :mod:`.reprocess` drives, and the messages a stage emits.

A stage is a node's message path without the node: configured like the node
(:func:`collab_joint_force.params.node_config` over the node's schema), it turns one input
message into the messages the node would publish on receiving it, as :data:`Emitted` tuples.
"""

from __future__ import annotations

from typing import Any, Dict, List, Protocol, Sequence, Tuple

Emitted = Tuple[str, int, bytes]          # (topic, log_time [ns], CDR bytes)


class Stage(Protocol):
    """A stage as :func:`.reprocess.reprocess` uses it (``STAGES[name](params, namespace)``).

    ``name`` the stage's, ``node`` its node's name (the parameter prefix); ``inputs`` the
    topics it reads; ``outputs`` topic -> (type, offered QoS profiles). A stage may also offer
    ``process_rows(rows) -> rows`` (:class:`~.batch.Rows`, outputs carrying their input's
    ``origin``) for a run of messages, which must emit what :meth:`process` would.
    """

    name: str
    node: str
    inputs: Sequence[str]
    outputs: Dict[str, Tuple[str, List[Dict[str, Any]]]]

    @staticmethod
    def schema() -> Sequence[Any]:
        """The node's parameter schema."""

    def process(self, topic: str, log_time: int, data: bytes) -> List[Emitted]:
        """One input message -> the messages the live node would publish on receiving it."""

    def summary(self) -> Dict[str, int]:
        """Counters like the live node's diagnostics."""
