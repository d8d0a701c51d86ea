"""The checks of one value of a scenario document (:mod:`.spec` puts them together): a number,
a profile, a mapping and its keys, node parameters against their schema. Each failure is a
:class:`ScenarioError` naming where (the file and the key) and why.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional

from collab_joint_force.core.sim.profiles import Profile
from collab_joint_force.params import check_value, Param


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable or invalid; the message says where and why."""


def err(where: str, msg: str) -> ScenarioError:
    """The error ``where: msg``."""
    return ScenarioError(f'{where}: {msg}')


def number(doc: Mapping[str, Any], key: str, where: str, default: Any = None,
           positive: bool = False) -> float:
    """``doc[key]``, a finite number (> 0 with ``positive``); ``default`` when it is missing
    (None: the key is required)."""
    if key not in doc or doc[key] is None:
        if default is None:
            raise err(where, f'missing required key {key!r}')
        return float(default)
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise err(where, f'{key!r} must be a finite number, got {v!r}')
    if positive and v <= 0:
        raise err(where, f'{key!r} must be > 0, got {v!r}')
    return float(v)


def profile(value: Any, where: str, optional: bool = False) -> Optional[Profile]:
    """A profile spec as a :class:`Profile` (None when missing and ``optional``)."""
    if value is None:
        if optional:
            return None
        raise err(where, 'missing (a number or a profile spec)')
    try:
        return Profile.from_spec(value)
    except (ValueError, TypeError) as exc:
        raise err(where, str(exc)) from None


def mapping(value: Any, where: str) -> Dict[str, Any]:
    """A mapping as a dict, {} for None."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise err(where, f'must be a mapping, got {value!r}')
    return dict(value)


def check_keys(doc: Mapping[str, Any], allowed: set, where: str) -> None:
    """No key of ``doc`` outside ``allowed``."""
    extra = sorted(set(doc) - allowed)
    if extra:
        raise err(where, f'unknown key(s) {extra}; allowed: {sorted(allowed)}')


def typed(schema: List[Param], params: Mapping[str, Any], where: str,
          runtime: bool = False) -> Dict[str, Any]:
    """Check node parameters against the node's schema; ints become floats where needed."""
    by_name = {p.name: p for p in schema}
    out = {}
    for name, value in params.items():
        spec = by_name.get(name)
        if spec is None:
            raise err(where, f'unknown parameter {name!r}')
        if runtime and spec.read_only:
            raise err(where, f'parameter {name!r} is read-only at run time')
        if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        reason = check_value(spec, value)
        if reason:
            raise err(where, reason)
        out[name] = value
    return out
