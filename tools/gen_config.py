"""Write collab_joint_force/config/<node>.yaml from each node's parameter schema."""

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from collab_joint_force.params import to_yaml  # noqa: E402
from collab_joint_force.schemas import NODES, schema_module  # noqa: E402

CONFIG = pathlib.Path(__file__).resolve().parents[1] / 'collab_joint_force' / 'config'

for node in NODES:
    (CONFIG / f'{node}.yaml').write_text(to_yaml(node, schema_module(node).SCHEMA))
    print(f'wrote {CONFIG / node}.yaml')
