"""The package's layering, read from its source with ``ast`` (nothing is imported).

Every ``import`` and ``from ... import`` of every module of ``collab_joint_force`` counts, at
module level and inside functions alike (a lazy import is still a dependency), relative
imports resolved against the module's package. From them:

* every module has a place in :data:`LAYERS` (the same table as the README's layout section)
  and imports only its own layer or lower ones; in a layer marked *apart* the units import
  none of one another;
* no two folders import each other (no cycle between folders, each top-level module counting
  as a folder of its own), and no import cycle between modules;
* ``core/`` (the pure numpy core) imports only ``core/``, numpy and the standard library;
* above ``nodes/``, only the modules whose job is to start or time nodes (:data:`RUNS_NODES`)
  import ``nodes/`` (and so rclpy): the scenario loader, the sweep and the rest of the
  benchmarks read their parameter tables from ``schemas/``.

Each failure names the file, the line and the rule it breaks.
"""

from __future__ import annotations

import ast
import pathlib
import sys
from typing import Dict, List, Optional, Set, Tuple

PACKAGE = 'collab_joint_force'
ROOT = pathlib.Path(__file__).resolve().parent.parent / PACKAGE

#: The layers, lowest first. A unit is a top-level module or package of the package ('' is its
#: ``__init__``: the name and the version) or, inside ``core/``, a module or package of
#: ``core/``; a module belongs to the longest unit that contains it. A unit may import its own
#: layer and the layers below it; in a layer marked apart (True) no unit imports another.
#: ``core.arrays`` (shared array types) and ``core.closed_loop`` (the closed-loop stepper over
#: the observer, the law and the plant) are the homes the issue 22 rewrite gives them.
LAYERS: Tuple[Tuple[Tuple[str, ...], bool], ...] = (
    (('', 'core', 'core.dynamics', 'core.metrics', 'core.arrays'), False),  # shared ground
    (('core.observer', 'core.sim', 'core.law'), True),      # over the ground, not each other
    (('core.closed_loop',), False),                         # the three in one loop
    (('params', 'conversions', 'cdr', 'qos', 'arm'), False),   # messages, params, QoS; the arm
    (('drive', 'bag'), False),                              # CANopen; MCAP storage
    (('schemas',), False),                                  # each node's parameters
    (('replay',), False),                                   # a bag through the nodes' paths
    (('nodes',), False),                                    # the ROS 2 nodes
    (('scenarios',), False),                                # the demo's runs and scores
    (('sweep', 'bench'), False),                            # the envelope; the benchmarks
    (('demo', 'bag_command', 'console'), False),            # the commands
)
LAYER_OF = {unit: i for i, (units, _) in enumerate(LAYERS) for unit in units}

#: Modules above ``nodes/`` that start or time nodes: importing ``nodes/`` is what they are for.
RUNS_NODES = {
    'scenarios.runner': 'runs the nodes of a scenario in one process',
    'scenarios.processes': 'runs the nodes as processes (with the node runtime executor)',
    'scenarios.harness': 'starts the recorder node of a run',
    'bench.node_cost': 'times the callbacks of the nodes',
    'bench.arm_nodes': "times the arm's nodes composed in one process",
    'bench.loop.probe': 'starts the nodes it times',
    'bench.loop.ros_floor': 'runs the rclpy floor on the node runtime',
    'bench.loop.floor': 'tunes its process as the node runtime does',
    'bench.loop.can': 'runs the CAN closed loop with the node runtime executor',
}


def _modules() -> Dict[str, pathlib.Path]:
    """Dotted name (without the package prefix; '' = the package) -> file."""
    mods = {}
    for path in sorted(ROOT.rglob('*.py')):
        parts = list(path.relative_to(ROOT).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        mods['.'.join(parts)] = path
    return mods


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == '__init__.py'


def _local(dotted: str) -> Optional[str]:
    """``collab_joint_force.a.b`` -> the deepest module of the package it names ('a.b' or 'a'),
    None for a name outside the package."""
    if dotted != PACKAGE and not dotted.startswith(PACKAGE + '.'):
        return None
    parts = dotted.split('.')[1:]
    while parts and '.'.join(parts) not in MODULES:
        parts.pop()
    return '.'.join(parts)


def _imports(name: str) -> List[Tuple[str, int]]:
    """Every module ``name`` imports: (dotted name, line), package-local ones absolute."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), str(path))
    package = name if _is_package(name) else name.rpartition('.')[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = [PACKAGE] + (package.split('.') if package else [])
                base = base[:len(base) - node.level + 1]
                assert len(base) >= 1, f'{path}:{node.lineno}: relative import above the package'
                stem = '.'.join(base + ([node.module] if node.module else []))
            else:
                stem = node.module
            if stem == '__future__':
                continue
            for a in node.names:                # ``from pkg import module`` names a module
                sub = f'{stem}.{a.name}'
                local = _local(sub)
                is_module = local is not None and PACKAGE + '.' + local == sub
                found.append((sub if is_module else stem, node.lineno))
    return found


def _graph() -> Dict[str, Dict[str, int]]:
    """Package module -> {package module it imports: line}."""
    graph: Dict[str, Dict[str, int]] = {}
    for name in MODULES:
        edges = graph.setdefault(name, {})
        for dotted, line in _imports(name):
            local = _local(dotted)
            if local is not None and local != name:
                edges.setdefault(local, line)
    return graph


def _cycles(graph: Dict[str, Dict[str, int]]) -> List[List[str]]:
    """One cycle through each strongly connected component of more than one module."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    on_stack: Set[str] = set()
    components = []

    def visit(v: str) -> None:               # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                components.append(set(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    cycles = []
    for comp in components:                  # a shortest way back to the first module
        start = min(comp)
        paths = {start: [start]}
        frontier = [start]
        cycle = None
        while frontier and cycle is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w == start:
                        cycle = paths[v] + [start]
                        break
                    if w in comp and w not in paths:
                        paths[w] = paths[v] + [w]
                        nxt.append(w)
                if cycle:
                    break
            frontier = nxt
        cycles.append(cycle)
    return cycles


def _show(graph: Dict[str, Dict[str, int]], cycle: List[str]) -> str:
    return ' -> '.join(f'{a} (line {graph[a][b]})' for a, b in zip(cycle, cycle[1:])) + \
        f' -> {cycle[-1]}'


def _where(name: str, line: int) -> str:
    """'collab_joint_force/a/b.py:line' of a module (of a made-up one, its would-be path)."""
    path = MODULES[name].relative_to(ROOT.parent) if name in MODULES else \
        pathlib.Path(PACKAGE, *name.split('.')).with_suffix('.py')
    return f'{path}:{line}'


def _unit(name: str) -> Optional[str]:
    """The unit of :data:`LAYERS` that holds module ``name`` (None: it has no place)."""
    parts = name.split('.')
    while parts:
        if '.'.join(parts) in LAYER_OF:
            return '.'.join(parts)
        parts.pop()
    return None


def _layering(imports: Dict[str, List[Tuple[str, int]]]) -> List[str]:
    """Each import of ``imports`` (module -> [(package module it imports, line)]) that breaks
    :data:`LAYERS`, as 'file:line: ... (the rule)'."""
    bad = []
    for name, found in sorted(imports.items()):
        here = _unit(name)
        for other, line in found:
            there = _unit(other)
            if here is None or there is None or here == there:
                continue
            mine, theirs = LAYER_OF[here], LAYER_OF[there]
            if theirs > mine:
                bad.append(f'{_where(name, line)}: {name} (layer {mine}: {here or PACKAGE}) '
                           f'imports {other} (layer {theirs}: {there}): an upward import')
            elif theirs == mine and LAYERS[mine][1]:
                bad.append(f'{_where(name, line)}: {name} imports {other}: {here} and {there} '
                           f'share layer {mine}, whose units import none of one another')
    return bad


def _local_imports(name: str) -> List[Tuple[str, int]]:
    """Every import of ``name`` inside the package: (module it names, line), each line."""
    found = []
    for dotted, line in _imports(name):
        local = _local(dotted)
        if local is not None and local != name:
            found.append((local, line))
    return found


def _folder(name: str) -> str:
    """The folder of a module: its package ('' for the top), each top-level module one of its
    own (``params``, ``demo``, ...), a package's ``__init__`` its package. The modules at the
    root of ``core/`` are each a unit of :data:`LAYERS` (the ground below the observer, the law
    and the plant; the closed-loop stepper above them), so each is a folder of its own too."""
    if '.' not in name or (name in MODULES and _is_package(name)):
        return name
    parent = name.rpartition('.')[0]
    return name if parent == 'core' else parent


def _path(folder: str) -> str:
    """How a folder is shown: ``core/law/``, ``params.py``."""
    if folder and not _is_package(folder):
        return folder.replace('.', '/') + '.py'
    return (folder.replace('.', '/') if folder else PACKAGE) + '/'


def _folder_graph(graph: Dict[str, Dict[str, int]]) -> Dict[str, Dict[str, str]]:
    """Folder -> {folder it imports: 'file:line' of one such import}."""
    folders: Dict[str, Dict[str, str]] = {_folder(name): {} for name in graph}
    for name, edges in sorted(graph.items()):
        for other, line in sorted(edges.items()):
            if _folder(other) != _folder(name):
                folders[_folder(name)].setdefault(_folder(other), _where(name, line))
    return folders


def test_the_walk_sees_the_package() -> None:
    """The walk finds the modules and the kinds of import the other tests rely on, and each
    check fails on the graph it is meant to refuse."""
    graph = _graph()
    assert {'core.observer.momentum', 'core.observer.discrete', 'replay.reprocess',
            'nodes.observer'} <= set(graph)
    assert 'core.observer.discrete' in graph['core.observer.momentum']  # module level, relative
    assert 'cdr' in graph['replay.observer_stage']                    # absolute
    assert 'conversions' in graph['replay.observer_stage']            # inside a function
    assert 'replay.batch' in graph['replay.observer_stage']            # ``from .batch import``
    assert _cycles({'a': {'b': 1}, 'b': {'c': 2}, 'c': {'a': 3}, 'd': {'a': 4}}) == \
        [['a', 'b', 'c', 'a']]
    assert _unit('core.observer.momentum') == 'core.observer'
    assert _unit('bench.loop.probe') == 'bench' and _unit('') == ''
    up = _layering({'core.dynamics': [('nodes.runtime', 7)], 'nodes.runtime': [('qos', 3)]})
    assert len(up) == 1 and 'core/dynamics.py:7' in up[0] and 'upward' in up[0], up
    side = _layering({'core.law.cycle': [('core.observer.state', 9), ('core.dynamics', 10)]})
    assert len(side) == 1 and 'core/law/cycle.py:9' in side[0], side
    folders = _folder_graph({'bag.storage': {'schemas.recorder': 2}, 'schemas.recorder': {},
                             'schemas': {'bag.storage': 5}, 'bag': {}})
    assert _cycles(folders) == [['bag', 'schemas', 'bag']], folders


def test_every_module_has_a_layer() -> None:
    lost = sorted(_where(name, 1) for name in MODULES if _unit(name) is None)
    assert not lost, 'modules without a place in LAYERS (add their unit to a layer):\n' + \
        '\n'.join(lost)


def test_no_upward_import() -> None:
    bad = _layering({name: _local_imports(name) for name in MODULES})
    assert not bad, 'imports against the layers (lowest first: ' + ' -> '.join(
        ', '.join(u or PACKAGE for u in units) for units, _ in LAYERS) + '):\n' + '\n'.join(bad)


def test_no_two_folders_import_each_other() -> None:
    """Every pair of folders that import each other, and a cycle through each longer knot."""
    folders = _folder_graph(_graph())
    shown = [f'{_path(a)} ({folders[a][b]}) <-> {_path(b)} ({folders[b][a]})'
             for a in sorted(folders) for b in sorted(folders[a]) if a < b and a in folders[b]]
    shown += [' -> '.join(f'{_path(a)} ({folders[a][b]})' for a, b in zip(c, c[1:]))
              + f' -> {_path(c[-1])}' for c in _cycles(folders) if len(c) > 3]
    assert not shown, 'folders that import each other (no cycle between folders):\n' + \
        '\n'.join(shown)


def test_no_import_cycle() -> None:
    graph = _graph()
    cycles = _cycles(graph)
    assert not cycles, 'import cycles:\n' + '\n'.join(_show(graph, c) for c in cycles)


def test_core_imports_only_core_numpy_and_the_standard_library() -> None:
    bad = []
    for name in MODULES:
        if name != 'core' and not name.startswith('core.'):
            continue
        for dotted, line in _imports(name):
            top = dotted.split('.')[0]
            local = _local(dotted)
            if local is not None:
                ok = local == 'core' or local.startswith('core.')
            else:
                ok = top == 'numpy' or top in sys.stdlib_module_names
            if not ok:
                bad.append(f'{_where(name, line)}: imports {dotted}')
    assert not bad, 'core/ must import only core/, numpy and the standard library:\n' + \
        '\n'.join(bad)


def test_above_nodes_only_what_starts_nodes_imports_them() -> None:
    """Above ``nodes/`` (where the layers allow it), only :data:`RUNS_NODES` import ``nodes/``;
    each of them does (an exemption nothing needs is gone)."""
    above = {name for name in MODULES
             if _unit(name) is not None and LAYER_OF[_unit(name)] > LAYER_OF['nodes']}
    assert set(RUNS_NODES) <= above, sorted(set(RUNS_NODES) - above)
    bad, used = [], set()
    for name in sorted(above):
        for other, line in _local_imports(name):
            if other.split('.')[0] != 'nodes':
                continue
            used.add(name)
            if name not in RUNS_NODES:
                bad.append(f'{_where(name, line)}: imports {other}')
    assert not bad, 'modules above nodes/ that do not start nodes import nodes/ (read a ' \
        'parameter table from schemas/ instead):\n' + '\n'.join(bad)
    assert set(RUNS_NODES) <= used, f'RUNS_NODES exempts what imports no node: ' \
        f'{sorted(set(RUNS_NODES) - used)}'
