"""Issue 13 in the scenario files: every shipped scenario passes the observer's resolution and
bias checks with the resolution its bridge states; a scenario change may call ~/identify."""

from __future__ import annotations

import json

import pytest

from collab_joint_force.scenarios.library import available, find, load, read_yaml
from collab_joint_force.scenarios.harness import scenario_message
from collab_joint_force.scenarios.spec import (DEFAULTS_FILE, FILES, merge_defaults, parse,
                                               refusals, ScenarioError)


@pytest.mark.parametrize('name', available())
def test_shipped_scenarios_pass_the_observer_checks(name: str) -> None:
    sc = load(name)
    for variant in sc.variants:
        params = sc.node_params(variant)['observer']
        assert 'torque_resolution' in params
        assert refusals(sc, variant) == [], (variant, refusals(sc, variant))


def test_sixteen_bit_encoder_refuses_the_controller_threshold() -> None:
    sc = load('observer_16bit')
    assert sc.node_params('proposed')['observer']['torque_resolution'] == \
        pytest.approx(0.9587, abs=1e-4)
    sc.variants['controller_threshold'] = {'observer': {'collision_threshold': 0.08}}
    (reason,) = refusals(sc, 'controller_threshold')
    assert '0.08 Nm' in reason and '0.9587 Nm' in reason and 'use >= 1.917 Nm' in reason


def _doc(changes: list) -> dict:
    doc = dict(read_yaml(find('observer_identify')), changes=changes)
    return merge_defaults(doc, read_yaml(FILES / DEFAULTS_FILE))


def test_a_change_may_call_identify() -> None:
    sc = parse(_doc([{'time': 5.0, 'node': 'observer', 'call': 'identify'}]))
    (ch,) = sc.changes
    assert ch.call == 'identify' and ch.params == {}
    msg = json.loads(scenario_message(sc, sc.ours))
    assert msg['changes'] == [{'time': 5.0, 'node': 'observer', 'set': {}, 'call': 'identify'}]
    for bad in ({'time': 5.0, 'node': 'observer', 'call': 'reboot'},
                {'time': 5.0, 'node': 'sim_bridge', 'call': 'identify'},
                {'time': 5.0, 'node': 'observer', 'call': 'identify', 'set': {'Ka': 1.0}}):
        with pytest.raises(ScenarioError, match='call must be one of'):
            parse(_doc([bad]))
