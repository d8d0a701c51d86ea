"""Each node's parameters without rclpy: the schema (name, default, range, description), the
whole-configuration check and the conversions from a configuration to the core's objects.

* :mod:`.sim_bridge`: the simulated joint (``plant_config``, ``environment``, ``TRUTH_FIELDS``)
* :mod:`.observer`: the momentum observer (``build_model``, ``observer_params``, ...)
* :mod:`.impedance_controller`: the force law (``law_config``, ``STATUS_FIELDS``)
* :mod:`.arm_controller`: the force law at an arm's end effector (``build_cycle``)
* :mod:`.recorder`: the bag recorder (``PACKAGE_TOPICS``)
* :mod:`.player`: the bag player
* :mod:`.drive_bridge`: the CANopen drives (``master_config``, ``per_joint``)

Each has ``SCHEMA`` and ``validate(config) -> [reasons]``. The nodes (``nodes/``), the offline
replay (``replay/``), the scenarios, the sweep and ``tools/gen_config.py`` read them; none needs a
ROS runtime to read a parameter table. Defaults the core also uses are taken from the core's
dataclasses (written once, there). The machinery (``Param``, ``node_config``,
``NodeParameters``) is :mod:`collab_joint_force.params`.

May import: ``core/``, ``params``, ``conversions``, ``cdr``, ``qos``, ``drive/``, ``bag/`` (the
layers below); not ``replay/``, ``nodes/`` or anything above.
"""

from __future__ import annotations

import importlib
from types import ModuleType

#: the nodes with parameters; ``schemas.<node>`` holds each one's table, ``nodes.<node>`` the node
NODES = ('sim_bridge', 'observer', 'impedance_controller', 'arm_controller', 'recorder',
         'player', 'drive_bridge')


def schema_module(node: str) -> ModuleType:
    """The schema module of ``node`` (one of :data:`NODES`)."""
    if node not in NODES:
        raise ValueError(f'no node {node!r}; one of {", ".join(NODES)}')
    return importlib.import_module(f'{__name__}.{node}')
