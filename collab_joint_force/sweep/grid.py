"""The envelope the force law must hold on: a grid of scenario cells built in code.

Axes (the generalization issue's grid):

* stiffness ``K`` {2000, 5000, 10000, 30000, 100000} N/m at the link end;
* surface motion {still; 0.5 deg at 0.2 Hz; 1 deg at 0.5 Hz; 0.3 deg at 1 Hz}, a sine added
  to the surface position from rest at ``MOTION_START`` (after the contact is made;
  :func:`motion_spec`), or ``ramp``: a
  still surface whose stiffness goes 3000 -> 30000 -> 3000 N/m over 8 s (linear, from
  ``MOTION_START``; this row replaces the stiffness axis);
* desired force {0.5 Nm; 2.9 Nm; 1.5 + 0.5 sin(2 pi 0.5 t) Nm};
* approach {1x: the still_* scenarios' 0.01 rad/s (2.5 mm/s at the link end); 4x}.

Rows of issue 23 (:data:`ROWS`, each with its own forces and approaches), 0.3 deg at 0.3 Hz:

* ``m0.3deg_0.3hz_t0``: the surface moving from t = 0 (``A sin(2 pi f t)``, away first), so
  the contact is made at whatever phase the approach meets; forces also ``fd1.5`` (the
  issue's case: 10000 N/m, Fd 1.5 Nm);
* ``vstep0.3deg_0.3hz``: a sine switched on at full speed at ``MOTION_START`` (``A sin(2 pi f
  (t - t0))``: the position continuous, the velocity a step, as a hand starts);
* ``kx3_m0.3deg_0.3hz``, ``kdiv3_m0.3deg_0.3hz``: the surface moving as :func:`motion_spec`
  and its stiffness stepping ``K / 3 -> K`` (x3) or ``K -> K / 3`` at ``K_STEP_AT`` (the
  column is the stiffer value); approach 1x;
* ``fdstep_m0.3deg_0.3hz``: the same motion and the desired force stepping 0.5 -> 2.9 or
  2.9 -> 0.5 Nm at ``K_STEP_AT``; approach 1x.

Every cell starts 4 mrad (1 mm) before the surface, with the reference ramping toward it and
stopping 10 mrad inside, the scenario defaults' sensor noise and quantization, and the SAME
node parameters everywhere (the node defaults): the law does not know which cell it is in.
A cell is a :class:`~collab_joint_force.scenarios.spec.Scenario`, parsed and validated like a
scenario file, with the two variants ``adaptive`` (ours) and ``constant`` (the baseline) of
``_defaults.yaml``.

Metrics per cell (:mod:`collab_joint_force.scenarios.measures`): ``mean_abs_ef`` (in contact,
from the first contact to the end), ``onset_overshoot`` (``max(F - Fd)`` before the surface
starts moving), ``overshoot`` (over the whole contact), ``peak_force``, ``contact_lost`` and
``ripple_rms`` (the force error above ~2.5 Hz over the last 2 s: a limit cycle of the contact
loop, the surface's own motion being slower).
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import math
from typing import Any, Dict, List, Optional

from collab_joint_force.scenarios.spec import Scenario

STIFFNESS = (2000.0, 5000.0, 10000.0, 30000.0, 100000.0)
#: name -> (amplitude [deg], frequency [Hz]); 'still' and 'ramp' have no motion
MOTIONS: Dict[str, Optional[tuple]] = {
    'still': None, 'm0.5deg_0.2hz': (0.5, 0.2), 'm1deg_0.5hz': (1.0, 0.5),
    'm0.3deg_1hz': (0.3, 1.0), 'ramp': None}
FORCES: Dict[str, Any] = {
    'fd0.5': 0.5, 'fd2.9': 2.9,
    'fd_sine': {'type': 'sine', 'offset': 1.5, 'amplitude': 0.5, 'freq_hz': 0.5}}
APPROACH = {'1x': 1.0, '4x': 4.0}
K_STEP_AT = 3.0            # s: the stiffness / desired-force steps of the issue-23 rows
STEP_IMPACT = 0.1          # s after the kx3 step: a collision flagged then is the step's
#: the desired forces of the issue-23 rows beside FORCES
EXTRA_FORCES: Dict[str, Any] = {
    'fd1.5': 1.5,
    'fd0.5to2.9': {'type': 'steps', 'times': [K_STEP_AT], 'values': [2.9], 'initial': 0.5},
    'fd2.9to0.5': {'type': 'steps', 'times': [K_STEP_AT], 'values': [0.5], 'initial': 2.9}}
ALL_FORCES: Dict[str, Any] = {**FORCES, **EXTRA_FORCES}
ROW_MOTION = (0.3, 0.3)    # deg, Hz: the issue-23 rows' motion
#: issue-23 rows: name -> (forces, approaches)
ROWS: Dict[str, tuple] = {
    'm0.3deg_0.3hz_t0': (('fd0.5', 'fd1.5', 'fd2.9', 'fd_sine'), ('1x', '4x')),
    'vstep0.3deg_0.3hz': (tuple(FORCES), ('1x', '4x')),
    'kx3_m0.3deg_0.3hz': (tuple(FORCES), ('1x',)),
    'kdiv3_m0.3deg_0.3hz': (tuple(FORCES), ('1x',)),
    'fdstep_m0.3deg_0.3hz': (('fd0.5to2.9', 'fd2.9to0.5'), ('1x',))}
V_APPROACH = 0.01          # rad/s: the still_* scenarios' approach (2.5 mm/s)
SURFACE = 0.3              # rad
GAP = 0.004                # rad before the surface at the start
INSIDE = 0.01              # rad: the reference stops this far inside the surface
MOTION_START = 1.0         # s: the surface starts moving (or its stiffness ramping) then
RAMP = (3000.0, 30000.0, 4.0)   # from, to [N/m], half-period [s]: up for 4 s, down for 4 s
RIPPLE_WINDOW = 2.0        # s at the end of a run


def force_max(force: str) -> float:
    """The largest desired force of an ``ALL_FORCES`` entry [Nm]."""
    f = ALL_FORCES[force]
    if not isinstance(f, dict):
        return float(f)
    if f['type'] == 'steps':
        return max([f['initial']] + list(f['values']))
    return f['offset'] + f['amplitude']


@dataclass(frozen=True)
class Cell:
    """One point of the grid; ``stiffness`` is None on the ramp row."""

    motion: str
    stiffness: Optional[float]
    force: str
    approach: str

    @property
    def name(self) -> str:
        k = 'k3000-30000' if self.stiffness is None else f'k{int(self.stiffness)}'
        return f'{k}_{self.motion}_{self.force}_{self.approach}'

    @property
    def k_max(self) -> float:
        """The stiffest the surface gets [N/m]."""
        return RAMP[1] if self.stiffness is None else self.stiffness

    @property
    def fd_max(self) -> float:
        return force_max(self.force)

    @property
    def duration(self) -> float:
        if self.motion == 'ramp':
            return MOTION_START + 2 * RAMP[2] + 1.0
        if self.motion in ROWS:
            return MOTION_START + max(4.0, 1.0 / ROW_MOTION[1])
        spec = MOTIONS[self.motion]
        if spec is None:
            return 3.0
        return MOTION_START + max(4.0, 1.0 / spec[1])

    @property
    def approach_x(self) -> float:
        return APPROACH[self.approach]

    @property
    def t_move(self) -> Optional[float]:
        """When the surface starts moving or its stiffness changing [s]; None: still."""
        if self.motion == 'still':
            return None
        return 0.0 if self.motion.endswith('_t0') else MOTION_START

    def still_twin(self) -> Optional['Cell']:
        """The same cell on a still surface of its initial stiffness (None if still)."""
        if self.t_move is None:
            return None
        k0 = RAMP[0] if self.motion == 'ramp' else float(self.stiffness or 0.0)
        if self.motion.startswith('kx3'):
            k0 = k0 / 3.0
        return Cell('still', k0, self.force, self.approach)

    def document(self) -> Dict[str, Any]:
        return document(self)

    def as_dict(self) -> Dict[str, Any]:
        return {'name': self.name, 'motion': self.motion, 'stiffness': self.stiffness,
                'force': self.force, 'approach': self.approach, 'fd_max': self.fd_max,
                'k_max': self.k_max, 'approach_x': self.approach_x, 't_move': self.t_move,
                'kind': 'grid', 'onset_window': self.t_move != 0.0,
                'peak_allow': 2.0 * self.fd_max if self.motion.startswith('kx3') else 0.0}


def cells() -> List[Cell]:
    """The whole grid: 5 stiffnesses x 4 motions + the ramp row, x 3 forces x 2 approaches,
    then the issue-23 rows (:data:`ROWS`) over the stiffnesses."""
    envs = [(m, k) for m in MOTIONS if m != 'ramp' for k in STIFFNESS] + [('ramp', None)]
    out = [Cell(m, k, f, a) for (m, k), f, a in itertools.product(envs, FORCES, APPROACH)]
    for row, (forces, approaches) in ROWS.items():
        out += [Cell(row, k, f, a)
                for k, f, a in itertools.product(STIFFNESS, forces, approaches)]
    return out


def quick_cells() -> List[Cell]:
    """12 cells spanning the grid's corners and the cases that broke the law before."""
    pick = [('still', 2000.0, 'fd0.5', '1x'), ('still', 100000.0, 'fd2.9', '1x'),
            ('still', 100000.0, 'fd2.9', '4x'), ('still', 30000.0, 'fd0.5', '1x'),
            ('m0.5deg_0.2hz', 10000.0, 'fd2.9', '1x'), ('m1deg_0.5hz', 10000.0, 'fd_sine', '1x'),
            ('m1deg_0.5hz', 2000.0, 'fd0.5', '4x'), ('m0.3deg_1hz', 10000.0, 'fd_sine', '1x'),
            ('m0.3deg_1hz', 100000.0, 'fd0.5', '1x'), ('m0.3deg_1hz', 5000.0, 'fd2.9', '4x'),
            ('ramp', None, 'fd2.9', '1x'), ('ramp', None, 'fd_sine', '4x')]
    return [Cell(*p) for p in pick]


def motion_spec(amplitude: float, freq_hz: float) -> Dict[str, Any]:
    """The surface's motion from rest at ``MOTION_START``: ``A (1 - cos(2 pi f (t - t0)))``
    toward +q (away from the joint first), a sine of amplitude ``A`` about ``A`` whose
    position and velocity are continuous (a sine switched on at full speed is a velocity
    step, an impact, not a moving surface)."""
    return {'type': 'sum', 'terms': [
        {'type': 'sine', 'amplitude': amplitude, 'freq_hz': freq_hz, 'phase': -math.pi / 2,
         'start': MOTION_START},
        {'type': 'steps', 'times': [MOTION_START], 'values': [amplitude], 'initial': 0.0}]}


def _row_environment(cell: Cell) -> Dict[str, Any]:
    """The surface of an issue-23 row (module docstring)."""
    amp, f = math.radians(ROW_MOTION[0]), ROW_MOTION[1]
    k = float(cell.stiffness or 0.0)
    env: Dict[str, Any] = {'surface_position': SURFACE, 'stiffness': k}
    if cell.motion.endswith('_t0'):
        env['surface_motion'] = {'type': 'sine', 'amplitude': amp, 'freq_hz': f}
    elif cell.motion.startswith('vstep'):
        env['surface_motion'] = {'type': 'sine', 'amplitude': amp, 'freq_hz': f,
                                 'start': MOTION_START}
    else:
        env['surface_motion'] = motion_spec(amp, f)
    if cell.motion.startswith(('kx3', 'kdiv3')):
        lo, hi = (k / 3.0, k) if cell.motion.startswith('kx3') else (k, k / 3.0)
        env['stiffness'] = {'type': 'steps', 'times': [K_STEP_AT], 'values': [hi],
                            'initial': lo}
    return env


def document(cell: Cell) -> Dict[str, Any]:
    """The cell as a scenario document (before ``_defaults.yaml`` is merged under it)."""
    if cell.motion in ROWS:
        env = _row_environment(cell)
    else:
        env = _environment(cell)
    doc = base_document(cell.name, cell.approach_x, env, ALL_FORCES[cell.force],
                        cell.duration)
    if cell.motion.startswith('kx3'):
        # the x3 step is a load step of 2 F (>= 1 Nm) within one cycle at an unchanged
        # command: to the observer the same signal as a push of that size, which the
        # detector must flag (a 1 Nm push on 2.9 Nm within 30 ms): a collision flagged within
        # STEP_IMPACT of it is a true one, declared like the stiffening_moving scenario's
        doc['metrics']['false_collisions'] = {
            'windows': [[0.0, K_STEP_AT], [K_STEP_AT + STEP_IMPACT, cell.duration]]}
    return doc


def _environment(cell: Cell) -> Dict[str, Any]:
    env: Dict[str, Any] = {'surface_position': SURFACE}
    if cell.motion == 'ramp':
        lo, hi, half = RAMP
        env['stiffness'] = {'type': 'piecewise_linear',
                            'times': [MOTION_START, MOTION_START + half,
                                      MOTION_START + 2 * half],
                            'values': [lo, hi, lo]}
    else:
        env['stiffness'] = cell.stiffness
        spec = MOTIONS[cell.motion]
        if spec is not None:
            env['surface_motion'] = motion_spec(math.radians(spec[0]), spec[1])
    return env


def base_document(name: str, approach_x: float, env: Dict[str, Any], fd: Any,
                  T: float) -> Dict[str, Any]:
    """A sweep cell's scenario document: the approach at ``approach_x`` times
    ``V_APPROACH`` from ``GAP`` before the surface to ``INSIDE`` it, ``env`` the surface,
    ``fd`` the desired force spec, ``T`` the duration [s] (module docstring)."""
    speed = V_APPROACH * approach_x
    q0 = SURFACE - GAP
    reach = GAP + INSIDE
    return {
        'name': name, 'title': f'sweep cell {name}', 'section': 'sweep',
        'duration': T, 'q0': q0,
        'reference': {'type': 'ramp', 'start': 0.0, 'initial': q0, 'slope': speed,
                      'end': reach / speed},
        'desired_force': fd, 'environment': env,
        # the grid measures the force laws: a collision flagged on a cell (there is none to
        # flag: each one is a false collision, scored as such) must not also stop the law
        # and corrupt its tracking figures, so the reaction is ignore (log only)
        'nodes': {'impedance_controller': {'collision_reaction': 'ignore'}},
        'metrics': {
            'mean_abs_ef': {}, 'overshoot': {}, 'peak_force': {}, 'contact_lost': {},
            'onset_overshoot': {'type': 'overshoot', 'window': [0.0, MOTION_START]},
            'ripple_rms': {'window': [T - RIPPLE_WINDOW, T]}},
        'targets': {}}


def scenario(cell: Any, ours: Optional[Dict[str, Dict[str, Any]]] = None) -> Scenario:
    """The cell as a validated scenario (``_defaults.yaml`` merged under it); ``ours``:
    ``{node: {param: value}}`` set on our variant only (trying a tuning on the grid)."""
    from collab_joint_force.scenarios.library import read_yaml
    from collab_joint_force.scenarios.spec import DEFAULTS_FILE, FILES, merge_defaults, parse
    base = read_yaml(FILES / DEFAULTS_FILE) or {}
    doc = merge_defaults(cell.document(), base)
    for node, params in (ours or {}).items():
        variant = doc['variants'][doc['ours']]
        variant[node] = {**variant.get(node, {}), **params}
    return parse(doc, f'sweep cell {cell.name}')
