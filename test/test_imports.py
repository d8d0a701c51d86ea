"""The package's layering, read from its source with ``ast`` (nothing is imported).

Every ``import`` and ``from ... import`` of every module of ``collab_joint_force`` counts, at
module level and inside functions alike (a lazy import is still a dependency), relative
imports resolved against the module's package. From them:

* no import cycle anywhere in the package;
* ``core/`` (the pure numpy core) imports only ``core/``, numpy and the standard library;
* the offline path, the scenario loader, the sweep and the benchmarks (``bag/``,
  ``scenarios/``, ``sweep/``, ``bench/``) do not import ``nodes/`` (and so rclpy) to read a
  parameter table; the modules whose job is to start nodes (:data:`RUNS_NODES`) may;
* ``bag/`` imports nothing of what runs, scores or times scenarios (:data:`BAG_NOT`).
"""

from __future__ import annotations

import ast
import pathlib
import sys
from typing import Dict, List, Optional, Set, Tuple

PACKAGE = 'collab_joint_force'
ROOT = pathlib.Path(__file__).resolve().parent.parent / PACKAGE

#: Modules that start or time nodes (in-process runs, benchmarks of the nodes): importing
#: ``nodes/`` is what they are for.
RUNS_NODES = {
    'scenarios.runner': 'runs the nodes of a scenario in one process',
    'scenarios.processes': 'runs the nodes as processes (with the node runtime executor)',
    'scenarios.harness': 'starts the recorder node of a run',
    'bench.node_cost': 'times the callbacks of the nodes',
    'bench.loop.probe': 'starts the nodes it times',
    'bench.loop.ros_floor': 'runs the rclpy floor on the node runtime',
    'bench.loop.floor': 'tunes its process as the node runtime does',
    'bench.can_loop': 'runs the CAN closed loop with the node runtime executor',
}
NO_NODES = ('bag', 'scenarios', 'sweep', 'bench')
#: and the offline path does not import what runs or scores scenarios
BAG_NOT = ('nodes', 'scenarios', 'sweep', 'bench')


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


def test_the_walk_sees_the_package() -> None:
    """The walk finds the modules and the kinds of import the other tests rely on."""
    graph = _graph()
    assert {'core.observer.momentum', 'core.observer.discrete', 'replay.reprocess',
            'nodes.observer'} <= set(graph)
    assert 'core.observer.discrete' in graph['core.observer.momentum']  # module level, relative
    assert 'cdr' in graph['replay.observer_stage']                    # absolute
    assert 'conversions' in graph['replay.observer_stage']            # inside a function
    assert 'replay.batch' in graph['replay.observer_stage']            # ``from .batch import``
    assert _cycles({'a': {'b': 1}, 'b': {'c': 2}, 'c': {'a': 3}, 'd': {'a': 4}}) == \
        [['a', 'b', 'c', 'a']]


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
                bad.append(f'{MODULES[name].relative_to(ROOT.parent)}:{line}: imports {dotted}')
    assert not bad, 'core/ must import only core/, numpy and the standard library:\n' + \
        '\n'.join(bad)


def test_offline_path_loader_sweep_and_benchmarks_do_not_import_nodes() -> None:
    assert set(RUNS_NODES) <= set(MODULES), set(RUNS_NODES) - set(MODULES)
    bad = []
    for name in MODULES:
        if name.split('.')[0] not in NO_NODES or name in RUNS_NODES:
            continue
        for dotted, line in _imports(name):
            local = _local(dotted)
            if local is not None and (local == 'nodes' or local.startswith('nodes.')):
                bad.append(f'{MODULES[name].relative_to(ROOT.parent)}:{line}: imports {dotted}')
    assert not bad, 'imports from bag/, scenarios/, sweep/ or bench/ into nodes/:\n' + \
        '\n'.join(bad)


def test_bag_imports_nothing_above_it() -> None:
    bad = []
    for name in MODULES:
        if name.split('.')[0] != 'bag':
            continue
        for dotted, line in _imports(name):
            local = _local(dotted)
            if local is not None and local.split('.')[0] in BAG_NOT:
                bad.append(f'{MODULES[name].relative_to(ROOT.parent)}:{line}: imports {dotted}')
    assert not bad, f'bag/ imports from {"/, ".join(BAG_NOT)}/:\n' + '\n'.join(bad)
