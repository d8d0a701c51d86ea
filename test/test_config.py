"""Each node's YAML of defaults (installed to share/) agrees with its parameter schema."""

import pathlib

import pytest

from collab_joint_force.params import check_value, defaults, load_yaml_defaults
from collab_joint_force.schemas import NODES, schema_module

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'collab_joint_force' / 'config'


@pytest.mark.parametrize('node', sorted(NODES))
def test_yaml_matches_schema(node: str) -> None:
    module = schema_module(node)
    path = CONFIG / f'{node}.yaml'
    assert path.is_file(), f'{path} missing (run: python tools/gen_config.py)'
    from_yaml = load_yaml_defaults(str(path), node)
    from_schema = defaults(module.SCHEMA)
    assert from_yaml == from_schema, f'{path} disagrees with {module.__name__}.SCHEMA'
    for spec in module.SCHEMA:
        assert check_value(spec, spec.default) is None, f'{node}.{spec.name} default invalid'
        assert spec.description, f'{node}.{spec.name} has no description'
    assert module.validate(from_schema) == [], f'{node} defaults fail whole-config validation'
