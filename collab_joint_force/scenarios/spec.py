"""Declarative scenarios: load a YAML file, merge the shared defaults, validate everything.

A scenario file (``scenarios/files/<name>.yaml``, installed to
``share/collab_joint_force/scenarios/``) holds, all times in simulated seconds from the start:

``name`` (= the file stem), ``title``, ``section`` (where in the paper), ``duration`` [s], ``seed``
(sensor noise), ``q0`` [rad] initial link angle;
``desired_force`` (profile [Nm], the paper's Fd), ``reference`` (profile [rad], the free-motion
trajectory qd); ``controller`` (false: observer only, the reference goes straight to the drive
as ``position_command``);
``environment``: ``surface_position`` [rad], ``surface_motion`` (profile [rad] added to it),
``stiffness`` (N/m at the link end: a number, or a profile = a stiffness schedule),
``damping`` [N s/m], ``side`` (+1/-1); ``disturbance`` (profile [Nm] on the link);
``sensor``: the bridge's sensor parameters (``effort_noise_std``, ``effort_bias``,
``effort_source``, ``motor_encoder_bits``, ``link_encoder_bits``);
``nodes``: parameters per node (``sim_bridge``, ``observer``, ``impedance_controller``);
``changes``: ``[{time, node, set: {param: value}}]`` applied at run time as ``ros2 param set``
(or ``{time, node: observer, call: identify}``: a service call, as ``ros2 service call``);
``variants``: ``{name: {node: {param: value}}}`` the runs to compare on identical inputs, with
``ours`` and ``baseline`` naming two of them; ``metrics``: ``{name: {type?, params}}``
(:mod:`.measures`; a scenario with the controller also has :data:`IMPLICIT_METRICS`, the
collision metrics of issue 16, unless it declares them: ``false_collisions`` over the whole
run, with the target 0, and ``collision_residual_peak``, the margin to the threshold);
``targets``: ``{metric: {max?, min?, vs_baseline?}}`` (``vs_baseline: r``: ours <= r x
baseline); ``claims``: ``{metric: text}``, what the paper states.

Profiles are :mod:`collab_joint_force.core.sim.profiles` specs. ``_defaults.yaml`` is merged under
every scenario (``nodes`` per node and ``sensor`` and ``environment`` key by key, anything else
only when the scenario leaves it out). Every error is a :class:`ScenarioError` naming the file
and the key. Finding and loading files: :mod:`.library` (``load``, ``available``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import pathlib
from typing import Any, Dict, List, Mapping, Optional, Tuple

import yaml

from collab_joint_force.core.sim.profiles import Profile
from collab_joint_force.params import Param, check_value, defaults
from collab_joint_force.scenarios.checks import (check_keys, err, mapping, number, profile,
                                                 ScenarioError, typed)
from collab_joint_force.scenarios.measures import METRIC_TYPES
from collab_joint_force.schemas import schema_module

FILES = pathlib.Path(__file__).resolve().parent / 'files'
DEFAULTS_FILE = '_defaults.yaml'
NODE_NAMES = ('sim_bridge', 'observer', 'impedance_controller')
TOP_KEYS = {'name', 'title', 'section', 'duration', 'seed', 'q0', 'desired_force', 'reference',
            'controller', 'environment', 'disturbance', 'sensor', 'nodes', 'changes',
            'variants', 'ours', 'baseline', 'metrics', 'targets', 'claims'}
ENV_KEYS = {'surface_position', 'surface_motion', 'stiffness', 'damping', 'side'}
SENSOR_KEYS = {'effort_noise_std', 'effort_bias', 'effort_source', 'motor_encoder_bits',
               'link_encoder_bits'}
TARGET_KEYS = {'max', 'min', 'vs_baseline'}
#: bridge parameters the scenario sets itself (from environment, sensor, seed, q0)
#: the services a change may call, per node
CALLS = {'observer': ('identify',), 'impedance_controller': ('reset',)}
_OWNED = {'mode', 'seed', 'q0', 'surface_position', 'surface_motion', 'surface_stiffness',
          'stiffness_schedule', 'surface_damping', 'surface_side', 'disturbance'}

#: metrics every scenario with a controller has (declared ones replace them): no collision is
#: intended in a run unless the scenario says where (``false_collisions: {windows: ...}``)
IMPLICIT_METRICS: Dict[str, Dict[str, Any]] = {
    'false_collisions': {}, 'collision_residual_peak': {},
    # issue 24: never pressed above force_max, never held there (force_max, side: the run's)
    'above_force_max_s': {}, 'held_above_max_s': {}}
#: implicit metrics whose target is 0 unless the scenario declares the metric itself
IMPLICIT_ZERO = ('false_collisions', 'above_force_max_s', 'held_above_max_s')


def schemas() -> Dict[str, List[Param]]:
    """The parameter schema of each node a scenario runs."""
    return {n: schema_module(n).SCHEMA for n in NODE_NAMES}


def validators() -> Dict[str, Any]:
    """Each node's whole-configuration check ``validate(config) -> [reasons]``."""
    return {n: schema_module(n).validate for n in NODE_NAMES}


@dataclass(frozen=True)
class Change:
    """Parameters set on ``node`` at simulated time ``time`` [s]."""

    time: float
    node: str
    params: Dict[str, Any]
    call: str = ''     # a std_srvs/Trigger service of the node instead (see CALLS)


@dataclass
class Scenario:
    """A validated scenario; ``raw`` is the merged document (for the report and the bag)."""

    name: str
    title: str
    section: str
    duration: float
    seed: int
    q0: float
    desired_force: Profile
    reference: Profile
    controller: bool
    environment: Dict[str, Any]
    disturbance: Optional[Profile]
    sensor: Dict[str, Any]
    nodes: Dict[str, Dict[str, Any]]
    changes: List[Change]
    variants: Dict[str, Dict[str, Dict[str, Any]]]
    ours: str
    baseline: str
    metrics: Dict[str, Dict[str, Any]]
    targets: Dict[str, Dict[str, float]]
    claims: Dict[str, str]
    path: str = ''
    raw: Dict[str, Any] = field(default_factory=dict)

    @property
    def node_list(self) -> List[str]:
        """The nodes this scenario runs."""
        return list(NODE_NAMES if self.controller else NODE_NAMES[:2])

    def role(self, variant: str) -> str:
        """'ours', 'baseline' or '' for a variant name."""
        return 'ours' if variant == self.ours else ('baseline' if variant == self.baseline
                                                    else '')

    def bridge_params(self) -> Dict[str, Any]:
        """The sim_bridge parameters implied by environment, sensor, seed and q0."""
        env = self.environment
        p: Dict[str, Any] = {'mode': 'lockstep', 'seed': self.seed, 'q0': self.q0,
                             'surface_position': env['surface_position'],
                             'surface_damping': env['damping'], 'surface_side': env['side']}
        stiff = env['stiffness']
        if isinstance(stiff, Profile):
            p['stiffness_schedule'] = flow(stiff.spec)
            p['surface_stiffness'] = float(stiff.max_abs())
        else:
            p['surface_stiffness'] = float(stiff)
        if env['surface_motion'] is not None:
            p['surface_motion'] = flow(env['surface_motion'].spec)
        if self.disturbance is not None:
            p['disturbance'] = flow(self.disturbance.spec)
        p.update(self.sensor)
        return p

    def node_params(self, variant: str) -> Dict[str, Dict[str, Any]]:
        """Startup parameters of every node for one variant (typed as the schemas want)."""
        out = {n: dict(self.nodes.get(n, {})) for n in self.node_list}
        out['sim_bridge'] = {**out['sim_bridge'], **self.bridge_params()}
        if self.controller:
            out['impedance_controller'].setdefault('surface_side', self.environment['side'])
        for node, params in self.variants[variant].items():
            if node in out:
                out[node].update(params)
        # the observer checks its threshold against the resolution the bridge states
        out['observer'].setdefault('torque_resolution', _resolution(out['sim_bridge']))
        return out


def _resolution(bridge: Mapping[str, Any]) -> float:
    from dataclasses import fields
    from collab_joint_force.core.sim.plant_config import PlantConfig, torque_resolution
    names = {f.name for f in fields(PlantConfig)}
    return torque_resolution(PlantConfig(**{k: v for k, v in bridge.items() if k in names}))


def flow(spec: Any) -> str:
    """A profile spec as the one-line YAML flow string the bridge's parameters take."""
    return yaml.safe_dump(spec, default_flow_style=True, width=10 ** 6).strip()


def merge_defaults(doc: Dict[str, Any], base: Mapping[str, Any]) -> Dict[str, Any]:
    """``doc`` over ``base``: ``nodes`` (per node), ``sensor`` and ``environment`` key by key,
    everything else whole."""
    out = copy.deepcopy(dict(base))
    for key, value in doc.items():
        if key == 'nodes' and isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            nodes = {n: dict(v or {}) for n, v in out[key].items()}
            for n, params in value.items():
                nodes[n] = {**nodes.get(n, {}), **dict(params or {})}
            out[key] = nodes
        elif key in ('sensor', 'environment') and isinstance(value, Mapping) and \
                isinstance(out.get(key), Mapping):
            out[key] = {**out[key], **dict(value)}
        else:
            out[key] = copy.deepcopy(value)
    return out


def parse(doc: Any, where: str = '<scenario>', name: Optional[str] = None) -> Scenario:
    """Validate a merged scenario document and build a :class:`Scenario` (each part checked in
    the order of its key below, the first error raised)."""
    if not isinstance(doc, Mapping):
        raise err(where, f'a scenario must be a mapping, got {type(doc).__name__}')
    check_keys(doc, TOP_KEYS, where)
    sc_name, duration, seed, controller = _header(doc, where, name)
    env = _environment(mapping(doc.get('environment'), f'{where}: environment'), where)
    sensor = mapping(doc.get('sensor'), f'{where}: sensor')
    check_keys(sensor, SENSOR_KEYS, f'{where}: sensor')
    sch = schemas()
    sensor = typed(sch['sim_bridge'], sensor, f'{where}: sensor')
    nodes = _nodes(mapping(doc.get('nodes'), f'{where}: nodes'), sch, where)
    changes = _changes(doc.get('changes') or [], duration, sch, where)
    variants = _variants(mapping(doc.get('variants'), f'{where}: variants'), sch, where)
    ours, baseline = doc.get('ours'), doc.get('baseline')
    for key, val in (('ours', ours), ('baseline', baseline)):
        if val not in variants:
            raise err(where, f'{key!r} must name one of the variants {sorted(variants)}, '
                             f'got {val!r}')
    implicit = _implicit_metrics(nodes, env) if controller else {}
    metrics = _metrics(mapping(doc.get('metrics'), f'{where}: metrics'), implicit, where)
    targets = _targets(mapping(doc.get('targets'), f'{where}: targets'), metrics, implicit,
                       where)
    claims = {str(k): str(v) for k, v in mapping(doc.get('claims'),
                                                 f'{where}: claims').items()}
    sc = Scenario(
        name=sc_name, title=str(doc.get('title', sc_name)), section=str(doc.get('section', '')),
        duration=duration, seed=seed, q0=number(doc, 'q0', where, 0.0),
        desired_force=profile(doc.get('desired_force', 0.0), f'{where}: desired_force'),
        reference=profile(doc.get('reference', doc.get('q0', 0.0)), f'{where}: reference'),
        controller=controller, environment=env,
        disturbance=profile(doc.get('disturbance'), f'{where}: disturbance', True),
        sensor=sensor, nodes=nodes, changes=changes, variants=variants, ours=ours,
        baseline=baseline, metrics=metrics, targets=targets, claims=claims,
        raw=copy.deepcopy(dict(doc)))
    _check_bridge(sc, sch['sim_bridge'], where)
    return sc


def _header(doc: Mapping[str, Any], where: str,
            name: Optional[str]) -> Tuple[str, float, int, bool]:
    """(name, duration, seed, controller) of a scenario document, each checked."""
    sc_name = doc.get('name')
    if not isinstance(sc_name, str) or not sc_name:
        raise err(where, "missing 'name' (a string)")
    if name is not None and sc_name != name:
        raise err(where, f'name {sc_name!r} must equal the file name {name!r}')
    duration = number(doc, 'duration', where, positive=True)
    seed = doc.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise err(where, f"'seed' must be an integer >= 0, got {seed!r}")
    controller = doc.get('controller', True)
    if not isinstance(controller, bool):
        raise err(where, f"'controller' must be true or false, got {controller!r}")
    return sc_name, duration, seed, controller


def _environment(env_doc: Dict[str, Any], where: str) -> Dict[str, Any]:
    """``environment``: the surface (position, motion, stiffness, damping, side)."""
    check_keys(env_doc, ENV_KEYS, f'{where}: environment')
    stiff = _stiffness(env_doc, where)
    side = env_doc.get('side', 1)
    if side not in (1, -1) or isinstance(side, bool):
        raise err(where, f'environment.side must be +1 or -1, got {side!r}')
    return {'surface_position': number(env_doc, 'surface_position', f'{where}: environment',
                                       0.2),
            'surface_motion': profile(env_doc.get('surface_motion'),
                                      f'{where}: environment.surface_motion', True),
            'stiffness': stiff,
            'damping': number(env_doc, 'damping', f'{where}: environment', 0.0),
            'side': int(side)}


def _nodes(nodes_doc: Dict[str, Any], sch: Mapping[str, List[Param]],
           where: str) -> Dict[str, Dict[str, Any]]:
    """``nodes``: each node's parameters against its schema (the bridge's scenario-owned ones
    refused)."""
    check_keys(nodes_doc, set(NODE_NAMES), f'{where}: nodes')
    nodes = {}
    for n, params in nodes_doc.items():
        params = mapping(params, f'{where}: nodes.{n}')
        owned = sorted(set(params) & _OWNED) if n == 'sim_bridge' else []
        if owned:
            raise err(where, f'nodes.sim_bridge: {owned} come from environment, sensor, seed '
                             'and q0; set them there')
        nodes[n] = typed(sch[n], params, f'{where}: nodes.{n}')
    return nodes


def _changes(changes_doc: List[Any], duration: float, sch: Mapping[str, List[Param]],
             where: str) -> List[Change]:
    """``changes``: parameter sets and service calls at times in [0, duration), by time."""
    changes = []
    for i, ch in enumerate(changes_doc):
        w = f'{where}: changes[{i}]'
        ch = mapping(ch, w)
        check_keys(ch, {'time', 'node', 'set', 'call'}, w)
        t = number(ch, 'time', w)
        if not 0.0 <= t < duration:
            raise err(w, f'time {t:g} s must be within [0, duration {duration:g}) s')
        node = ch.get('node')
        if node not in NODE_NAMES:
            raise err(w, f'node must be one of {list(NODE_NAMES)}, got {node!r}')
        if 'call' in ch:
            if ch['call'] not in CALLS.get(node, ()) or 'set' in ch:
                raise err(w, f"call must be one of {CALLS} (without 'set'), got "
                             f"{ch['call']!r} on {node}")
            changes.append(Change(t, node, {}, ch['call']))
            continue
        params = mapping(ch.get('set'), f'{w}.set')
        if not params:
            raise err(w, "'set' must name at least one parameter")
        changes.append(Change(t, node, typed(sch[node], params, f'{w}.set', runtime=True)))
    changes.sort(key=lambda c: c.time)
    return changes


def _variants(variants_doc: Dict[str, Any], sch: Mapping[str, List[Param]],
              where: str) -> Dict[str, Dict[str, Dict[str, Any]]]:
    """``variants``: at least one run, each per-node parameters against the schemas."""
    if len(variants_doc) < 1:
        raise err(where, "'variants' must name at least one run")
    variants = {}
    for v, per_node in variants_doc.items():
        per_node = mapping(per_node, f'{where}: variants.{v}')
        check_keys(per_node, set(NODE_NAMES), f'{where}: variants.{v}')
        variants[str(v)] = {n: typed(sch[n], mapping(p, f'{where}: variants.{v}.{n}'),
                                     f'{where}: variants.{v}.{n}')
                            for n, p in per_node.items()}
    return variants


def _metrics(metrics_doc: Dict[str, Any], implicit: Mapping[str, Dict[str, Any]],
             where: str) -> Dict[str, Dict[str, Any]]:
    """``metrics``: each of a known type with its keys, plus the ``implicit`` ones (a run with
    the controller: :func:`_implicit_metrics`) it does not declare."""
    metrics = {}
    for m, spec in metrics_doc.items():
        spec = mapping(spec, f'{where}: metrics.{m}')
        mtype = spec.get('type', m)
        if mtype not in METRIC_TYPES:
            raise err(where, f'metrics.{m}: unknown metric type {mtype!r}; known: '
                             f'{sorted(METRIC_TYPES)}')
        check_keys(spec, set(METRIC_TYPES[mtype]) | {'type'}, f'{where}: metrics.{m}')
        metrics[str(m)] = spec
    for m, spec in implicit.items():
        metrics.setdefault(m, dict(spec))
    return metrics


def _targets(targets_doc: Dict[str, Any], metrics: Mapping[str, Any],
             implicit: Mapping[str, Dict[str, Any]], where: str) -> Dict[str, Dict[str, float]]:
    """``targets``: bounds on declared metrics; :data:`IMPLICIT_ZERO` at 0 unless the scenario
    declares the metric (or its target) itself."""
    targets = {}
    for m, tgt in targets_doc.items():
        tgt = mapping(tgt, f'{where}: targets.{m}')
        if m not in metrics:
            raise err(where, f'targets.{m}: no such metric; metrics: {sorted(metrics)}')
        check_keys(tgt, TARGET_KEYS, f'{where}: targets.{m}')
        targets[str(m)] = {k: number(tgt, k, f'{where}: targets.{m}') for k in tgt}
    for m in IMPLICIT_ZERO:
        if m in implicit and m not in targets and metrics[m] == implicit[m]:
            targets[m] = {'max': 0.0}
    return targets


def _implicit_metrics(nodes: Mapping[str, Any],
                      env: Mapping[str, Any]) -> Dict[str, Dict[str, Any]]:
    """The implicit metrics of a run with the controller, with their parameters."""
    return {m: _implicit(m, spec, nodes, env) for m, spec in IMPLICIT_METRICS.items()}


def _implicit(name: str, spec: Mapping[str, Any], nodes: Mapping[str, Any],
              env: Mapping[str, Any]) -> Dict[str, Any]:
    """An implicit metric's parameters: the force metrics take the controller's
    ``force_max`` (the scenario's, else the node's default) and the surface side."""
    out = dict(spec)
    if name in ('above_force_max_s', 'held_above_max_s'):
        ctrl = nodes.get('impedance_controller', {})
        dflt = {p.name: p.default for p in schemas()['impedance_controller']}
        out['force_max'] = float(ctrl.get('force_max', dflt['force_max']))
        if name == 'held_above_max_s':
            out['side'] = int(env.get('side', 1))
    return out


def _stiffness(env_doc: Mapping[str, Any], where: str) -> Any:
    """``environment.stiffness``: a number >= 0 or a schedule that never goes below 0."""
    key = f'{where}: environment.stiffness'
    stiff = env_doc.get('stiffness', 0.0)
    if isinstance(stiff, Mapping):
        prof = profile(stiff, key)
        low = prof.min_bound()
        if low < 0.0:
            raise ScenarioError(f'{key}: the schedule goes down to {low:g} N/m; a stiffness '
                                'must be >= 0 at every time (0 = no surface)')
        return prof
    value = number(env_doc, 'stiffness', f'{where}: environment', 0.0)
    if value < 0.0:
        raise ScenarioError(f'{key}: must be >= 0 N/m (0 = no surface), got {value:g}')
    return value


#: the scenario key each bridge parameter of :meth:`Scenario.bridge_params` comes from
_SOURCE = {'surface_stiffness': 'environment.stiffness',
           'stiffness_schedule': 'environment.stiffness',
           'surface_damping': 'environment.damping',
           'surface_position': 'environment.surface_position',
           'surface_motion': 'environment.surface_motion', 'surface_side': 'environment.side',
           'disturbance': 'disturbance', 'q0': 'q0', 'seed': 'seed'}


def _check_bridge(sc: Scenario, schema: List[Param], where: str) -> None:
    """The bridge parameters a scenario implies, against the bridge's ranges, each error
    naming the scenario key it comes from (not the bridge parameter)."""
    by_name = {p.name: p for p in schema}
    for name, value in sc.bridge_params().items():
        reason = check_value(by_name[name], value) if name in by_name else None
        if reason:
            key = _SOURCE.get(name, f'sensor.{name}')
            raise ScenarioError(f'{where}: {key}: {reason} (the bridge parameter it sets)')


def refusals(sc: Scenario, variant: str) -> List[str]:
    """Why the nodes would refuse to start with a variant's parameters (their own
    whole-configuration checks: stability regions and the like); empty when they start."""
    sch, val = schemas(), validators()
    out = []
    for node, params in sc.node_params(variant).items():
        try:
            cfg = {**defaults(sch[node]), **typed(sch[node], params, sc.name)}
        except ScenarioError as exc:
            out.append(f'{node}: {exc}')
            continue
        out += [f'{node}: {r}' for r in val[node](cfg)]
    return out
