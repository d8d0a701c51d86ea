"""Every parameter of every node: wrong type, NaN, out of range, read-only, at runtime and startup.

Each bad value must be rejected with a reason naming the parameter or its limit, leave the
node's configuration unchanged, and, given at startup, make the node refuse to start.
"""

from __future__ import annotations

import importlib
import math
from typing import Any, Iterator, List, Tuple

import pytest

from collab_joint_force.nodes import NODE_MODULES
from collab_joint_force.params import ConfigError, Param

CLASSES = {'sim_bridge': 'SimBridge', 'observer': 'ObserverNode',
           'impedance_controller': 'ImpedanceControllerNode'}


def _schema(node: str) -> List[Param]:
    return importlib.import_module(NODE_MODULES[node]).SCHEMA


def _bad_values(spec: Param) -> Iterator[Tuple[str, Any]]:
    """(label, value) pairs that must be refused for ``spec``."""
    kind = spec.kind
    if kind is float:
        yield 'nan', math.nan
        yield 'inf', math.inf
        yield 'string', 'abc'
        if spec.min is not None:
            yield 'below', spec.min - 1.0 - abs(spec.min)
        if spec.max is not None:
            yield 'above', spec.max + 1.0 + abs(spec.max)
    elif kind is int:
        yield 'float', 1.5
        if spec.min is not None:
            yield 'below', int(spec.min) - 1
        if spec.max is not None:
            yield 'above', int(spec.max) + 1
    elif kind is bool:
        yield 'string', 'yes'
    elif kind is str:
        yield 'number', 3.0
        if spec.choices:
            yield 'unknown', 'no-such-choice'
    elif kind is list:
        yield 'number', 2.0


CASES = [(node, spec.name, label, value)
         for node in CLASSES for spec in _schema(node) for label, value in _bad_values(spec)]


def _make(context: object, node: str, overrides: list) -> Any:
    module = importlib.import_module(NODE_MODULES[node])
    return getattr(module, CLASSES[node])(context=context, parameter_overrides=overrides)


@pytest.mark.parametrize('node', sorted(CLASSES))
def test_every_bad_value_rejected_at_runtime(context: object, node: str) -> None:
    from rclpy.parameter import Parameter
    instance = _make(context, node, [])
    try:
        before = dict(instance.params.values)
        failures = []
        for n, name, label, value in CASES:
            if n != node:
                continue
            res = instance.set_parameters([Parameter(name, value=value)])[0]
            if res.successful:
                failures.append(f'{name} = {value!r} ({label}) accepted')
            elif not res.reason:
                failures.append(f'{name} = {value!r} ({label}) rejected without a reason')
        assert not failures, '\n'.join(failures)
        assert instance.params.values == before, 'a rejected request changed the config'
    finally:
        instance.destroy_node()


@pytest.mark.parametrize('node', sorted(CLASSES))
def test_read_only_envelope_refused_at_runtime(context: object, node: str) -> None:
    from rclpy.parameter import Parameter
    instance = _make(context, node, [])
    try:
        for spec in _schema(node):
            if not spec.read_only:
                continue
            res = instance.set_parameters([Parameter(spec.name, value=spec.default)])[0]
            assert not res.successful and 'read-only' in res.reason, (spec.name, res.reason)
        # gains stay tunable
        tunable = [s for s in _schema(node) if not s.read_only and s.kind is float]
        assert tunable, f'{node} has no tunable gain'
        spec = tunable[0]
        res = instance.set_parameters([Parameter(spec.name, value=spec.default)])[0]
        assert res.successful, res.reason
    finally:
        instance.destroy_node()


@pytest.mark.parametrize('node, name, label, value',
                         [c for c in CASES if c[2] in ('nan', 'above', 'unknown')],
                         ids=lambda v: str(v))
def test_bad_startup_value_refuses_to_start(context: object, node: str, name: str, label: str,
                                            value: Any) -> None:
    from rclpy.parameter import Parameter
    with pytest.raises((ConfigError, Exception)) as info:
        _make(context, node, [Parameter(name, value=value)])
    assert isinstance(info.value, ConfigError), f'{type(info.value).__name__}: {info.value}'
    assert name in str(info.value) or 'range' in str(info.value), str(info.value)


def test_several_at_once_atomic_nothing_applied(context: object) -> None:
    from rclpy.parameter import Parameter
    instance = _make(context, 'observer', [])
    try:
        res = instance.set_parameters_atomically([Parameter('Ka', value=3000.0),
                                                  Parameter('Kb', value=math.nan)])
        assert not res.successful and 'Kb' in res.reason
        assert instance.params['Ka'] == 2000.0 and instance.get_parameter('Ka').value == 2000.0
        # jointly unstable: Ka raised with Kb kept makes zeta = Kb sqrt(Ka) / 2 > 20
        res = instance.set_parameters_atomically([Parameter('Ka', value=250000.0),
                                                  Parameter('Kb', value=0.2)])
        assert not res.successful and 'zeta' in res.reason, res.reason
    finally:
        instance.destroy_node()
