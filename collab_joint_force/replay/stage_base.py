"""What the offline stages (:mod:`.observer_stage`, :mod:`.controller_stage`) share.

A stage is a node's message path without the node: configured like the node
(:func:`collab_joint_force.params.node_config` over the node's schema), it turns one input
message into the messages the node would publish on receiving it, as :data:`Emitted` tuples.
"""

from __future__ import annotations

from typing import Tuple

Emitted = Tuple[str, int, bytes]          # (topic, log_time [ns], CDR bytes)
