"""The declarative parameter machinery: pure checks, and its rclpy semantics on a real node."""

import math

import pytest

from collab_joint_force.params import ConfigError, NodeParameters, Param, check_value, to_yaml

GAIN = Param('Ka', 2000.0, 'gain', '1/s^2', 1.0, 1e6)
ORDER = Param('order', 2, 'order', '', 1, 2)
LAW = Param('law', 'adaptive', 'law', choices=('adaptive', 'constant'))
LIMIT = Param('q_max', 1.0, 'limit', 'rad', -10.0, 10.0, read_only=True)


@pytest.mark.parametrize('value, fragment', [
    (math.nan, 'finite'), (math.inf, 'finite'), (0.5, 'outside its range [1, 1e+06]'),
    ('x', 'floating point'), (True, 'floating point')])
def test_check_value_rejects_float(value: object, fragment: str) -> None:
    reason = check_value(GAIN, value)
    assert reason is not None and fragment in reason and 'Ka' in reason


def test_check_value_accepts_and_other_kinds() -> None:
    assert check_value(GAIN, 3000.0) is None
    assert check_value(GAIN, 3000) is None
    assert 'integer' in check_value(ORDER, 1.5)
    assert 'outside' in check_value(ORDER, 3)
    assert 'one of adaptive, constant' in check_value(LAW, 'pid')
    assert check_value(LAW, 'constant') is None


def test_to_yaml_comments_and_values() -> None:
    text = to_yaml('n', [GAIN, LAW, LIMIT])
    assert 'Ka: 2000.0' in text and "law: 'adaptive'" in text
    assert 'read-only at run time' in text and '[1, 1e+06]' in text


def _node(context: object, overrides: list, validate=None, applied=None):
    from rclpy.node import Node
    node = Node('param_probe', context=context, parameter_overrides=overrides)

    def apply(cfg: dict, changed: dict) -> None:
        if applied is not None:
            applied.append(dict(changed))
    params = NodeParameters(node, [GAIN, ORDER, LAW, LIMIT], validate, apply)
    return node, params


def _pair_rule(cfg: dict) -> list:
    if cfg['order'] == 1 and cfg['Ka'] > 5000.0:
        return [f"Ka = {cfg['Ka']:g} > 5000 is unstable with order 1"]
    return []


def test_runtime_set_validates_whole_candidate(context: object) -> None:
    from rclpy.parameter import Parameter
    applied: list = []
    node, params = _node(context, [], _pair_rule, applied)
    try:
        res = node.set_parameters([Parameter('Ka', value=8000.0)])[0]
        assert res.successful and params['Ka'] == 8000.0
        assert applied[-1] == {'Ka': 8000.0}
        # the candidate (order 1 with Ka 8000) is unstable: rejected, nothing applied
        res = node.set_parameters([Parameter('order', value=1)])[0]
        assert not res.successful and '5000' in res.reason
        assert params['order'] == 2 and node.get_parameter('order').value == 2
        # an atomic request with one bad value applies none of it
        res = node.set_parameters_atomically([Parameter('Ka', value=3000.0),
                                              Parameter('law', value='pid')])
        assert not res.successful and 'law' in res.reason
        assert params['Ka'] == 8000.0 and node.get_parameter('Ka').value == 8000.0
        res = node.set_parameters([Parameter('Ka', value=math.nan)])[0]
        assert not res.successful and params['Ka'] == 8000.0
        # read-only at run time
        res = node.set_parameters([Parameter('q_max', value=5.0)])[0]
        assert not res.successful and params['q_max'] == 1.0
    finally:
        node.destroy_node()


def test_startup_values_go_through_the_same_checks(context: object) -> None:
    from rclpy.parameter import Parameter
    node, params = _node(context, [Parameter('Ka', value=4000.0),
                                   Parameter('q_max', value=2.0)], _pair_rule)
    assert params['Ka'] == 4000.0 and params['q_max'] == 2.0
    node.destroy_node()
    with pytest.raises(ConfigError, match='outside its range|out of range|Ka'):
        _node(context, [Parameter('Ka', value=0.1)])
    # jointly unstable at startup, though each value alone is fine
    with pytest.raises(ConfigError, match='5000'):
        _node(context, [Parameter('Ka', value=9000.0), Parameter('order', value=1)],
              _pair_rule)
