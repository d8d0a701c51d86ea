"""The parameter schemas and the paths that only read them need no ROS runtime.

``collab_joint_force.schemas`` holds each node's table, whole-configuration check and the
conversions to the core; the offline replay (``bag``), the scenario loader and the sweep read
it. A fresh interpreter imports them and must not have loaded rclpy (the node modules import
it, so a schema reached through ``nodes/`` fails here).
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

from collab_joint_force.schemas import NODES

REPO = pathlib.Path(__file__).resolve().parents[1]
#: modules that read parameter tables without running a node
READERS = ['collab_joint_force.schemas.' + n for n in NODES] + [
    'collab_joint_force.params', 'collab_joint_force.replay.reprocess',
    'collab_joint_force.replay.tool', 'collab_joint_force.scenarios.library',
    'collab_joint_force.sweep.offline', 'collab_joint_force.sweep.grid']


def test_schemas_and_their_readers_do_not_import_rclpy() -> None:
    code = ('import importlib, sys\n'
            f'for m in {READERS!r}:\n'
            '    importlib.import_module(m)\n'
            '    ros = sorted(k for k in sys.modules if k.split(".")[0] in '
            '("rclpy", "rcl_interfaces", "sensor_msgs"))\n'
            '    assert not ros, f"importing {m} imported {ros[:3]}"\n'
            'print("ok", len(sys.modules))\n')
    env = dict(os.environ, PYTHONPATH=str(REPO))
    res = subprocess.run([sys.executable, '-c', code], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0 and res.stdout.startswith('ok'), res.stdout + res.stderr


def test_every_node_reads_its_schema_from_the_schema_layer() -> None:
    import importlib
    from collab_joint_force.nodes import NODE_MODULES
    from collab_joint_force.schemas import schema_module
    for node in NODES:
        module = importlib.import_module(NODE_MODULES[node])
        assert module.SCHEMA is schema_module(node).SCHEMA, f'{node} has a schema of its own'
        assert module.validate is schema_module(node).validate, f'{node} validates itself'
