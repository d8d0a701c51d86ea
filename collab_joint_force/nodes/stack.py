"""``stack``: several of the package's nodes composed in one process, on one executor.

``ros2 run collab_joint_force stack [--nodes observer impedance_controller sim_bridge |
drive_bridge] [runtime options] [--ros-args ...]`` builds each named node (default: ``observer
impedance_controller``) as a separate rclpy node of this process and spins them all on one
executor (:func:`collab_joint_force.nodes.runtime.run`: ``EventsExecutor`` by default, the same
``--executor``, ``--decode``, ``--gc``, ``--rt-priority`` options as every node). It is what
rclcpp's ``component_container`` is for C++ nodes, which rclpy does not have: the nodes keep
their names, topics, parameters and parameter services (``ros2 param set /observer Ka
8000.0`` works as when the observer runs alone), but the joint state, the estimate and the
command no longer cross a process boundary, so the scheduler never has to wake another process
between them (the benchmark measures what that saves).

Every node gets the process's ``--ros-args`` (rcl's global arguments), with rcl's usual scoping:

* ``--params-file FILE``: a section per node name (``observer: {ros__parameters: ...}``) goes
  to that node only; ``/**:`` goes to every node. The generated
  ``share/collab_joint_force/config/<node>.yaml`` files can be passed together, one
  ``--params-file`` each.
* ``-p name:=value`` goes to *every* node that declares ``name`` (``-p expected_period:=0.001``
  sets the observer's and the controller's alike; ``-p Ka:=8000.0`` only the observer's, the
  one node declaring ``Ka``); a node ignores an override it does not declare. Every rclpy
  node declares ``use_sim_time``: with the bridge composed too, give it in the observer's
  and the controller's sections, not with ``-p`` (the bridge stamps with its own clock).
* ``-r from:=to`` remaps in every node; ``-r observer:joint_states:=/js`` only in the node
  named ``observer``. ``-r __node:=x`` would give every node the same name: rename one node
  with ``-r observer:__node:=x`` instead.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Callable, Dict, List, Optional, Sequence

from collab_joint_force.nodes.runtime import run
from collab_joint_force.params import ConfigError

#: factory(namespace of the runtime options, **rclpy Node kwargs such as context) -> node
Factory = Callable[..., Any]


def _sim_bridge(ns: argparse.Namespace, **kw: Any) -> Any:
    from collab_joint_force.nodes.sim_bridge import SimBridge
    return SimBridge(**kw)


def _observer(ns: argparse.Namespace, **kw: Any) -> Any:
    from collab_joint_force.nodes.observer import ObserverNode
    return ObserverNode(decode=ns.decode, **kw)


def _impedance_controller(ns: argparse.Namespace, **kw: Any) -> Any:
    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    return ImpedanceControllerNode(decode=ns.decode, **kw)


def _drive_bridge(ns: argparse.Namespace, **kw: Any) -> Any:
    from collab_joint_force.nodes.drive_bridge import DriveBridge, DriveError, SWITCH_INTERVAL
    sys.setswitchinterval(SWITCH_INTERVAL)     # as its own main does, for its SYNC thread
    try:
        return DriveBridge(**kw)
    except DriveError as exc:
        raise ConfigError(f'bring-up failed: {exc}') from None


#: the composable nodes, by node name, in the order they are built: the bridges last, so a
#: consumer whose parameters are rejected never leaves a drive brought up
FACTORIES: Dict[str, Factory] = {
    'observer': _observer,
    'impedance_controller': _impedance_controller,
    'sim_bridge': _sim_bridge,
    'drive_bridge': _drive_bridge,
}
DEFAULT_NODES = ('observer', 'impedance_controller')
DESCRIPTION = "The package's nodes composed in one process on one executor."


STACK_HELP = """
Every node gets the process's --ros-args, with rcl's scoping:
  --params-file FILE   a section per node name goes to that node only, /** to every node:
                         observer:
                           ros__parameters: {Ka: 8000.0}
                         impedance_controller:
                           ros__parameters: {M: 1.5}
                       the installed share/collab_joint_force/config/<node>.yaml files can
                       be given together, one --params-file each
  -p NAME:=VALUE       goes to every node that declares NAME (give use_sim_time in the
                       observer's and controller's sections when the bridge is composed)
  -r FROM:=TO          remaps in every node; -r observer:FROM:=TO only in the observer;
                       rename one node with -r observer:__node:=NAME
Example:
  stack --nodes observer impedance_controller sim_bridge --ros-args \\
    --params-file observer.yaml --params-file impedance_controller.yaml"""


def add_args(parser: argparse.ArgumentParser) -> None:
    """``--nodes``: which nodes to compose; the help's per-node ``--ros-args`` sections."""
    parser.epilog = (parser.epilog or '') + '\n' + STACK_HELP
    parser.add_argument('--nodes', nargs='+', choices=list(FACTORIES),
                        default=list(DEFAULT_NODES), metavar='NODE',
                        help=f'nodes to run, of {", ".join(FACTORIES)} '
                        f'(default: {" ".join(DEFAULT_NODES)})')


def node_order(names: Sequence[str]) -> List[str]:
    """``names`` without repeats, in the order of :data:`FACTORIES`."""
    return [n for n in FACTORIES if n in set(names)]


def build(ns: argparse.Namespace, factories: Optional[Dict[str, Factory]] = None,
          **node_kwargs: Any) -> List[Any]:
    """The nodes named by ``ns.nodes``, each built by its factory (``factories`` overrides
    :data:`FACTORIES`, as the benchmark does to time them); ``node_kwargs`` go to every
    node (``context=`` in tests). A node whose parameters are rejected raises
    :class:`ConfigError` naming it; the nodes already built are closed (a drive bridge
    disables its drives) and destroyed."""
    table = FACTORIES if factories is None else factories
    nodes: List[Any] = []
    name = ''
    try:
        for name in node_order(ns.nodes):
            nodes.append(table[name](ns, **node_kwargs))
    except BaseException as exc:
        for node in reversed(nodes):
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        if isinstance(exc, ConfigError):
            if exc.node:             # NodeParameters named it already (a remapped name too)
                raise
            raise ConfigError(str(exc), name) from None
        raise
    return nodes


def main(argv: Optional[List[str]] = None,
         factories: Optional[Dict[str, Factory]] = None) -> int:
    """``ros2 run collab_joint_force stack [--nodes ...] [--ros-args ...]``."""
    return run(lambda ns: build(ns, factories), DESCRIPTION, argv, add_args)


if __name__ == '__main__':
    sys.exit(main())
