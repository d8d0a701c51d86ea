"""What the offline stages (:mod:`.observer_stage`, :mod:`.controller_stage`) share.

A stage is a node's message path without the node: it is configured like the node (its
schema's defaults, the overrides checked value by value, then the node's whole-configuration
check: :func:`node_config`) and turns one input message into the messages the node would
publish on receiving it (:data:`Emitted`).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Sequence, Tuple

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
