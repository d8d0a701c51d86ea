"""Write collab_joint_force/config/<node>.yaml from each node's parameter schema."""

import importlib
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from collab_joint_force.nodes import NODE_MODULES  # noqa: E402
from collab_joint_force.params import to_yaml  # noqa: E402

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'collab_joint_force' / 'config'

for node, module in NODE_MODULES.items():
    schema = importlib.import_module(module).SCHEMA
    (CONFIG / f'{node}.yaml').write_text(to_yaml(node, schema))
    print(f'wrote {CONFIG / node}.yaml')
