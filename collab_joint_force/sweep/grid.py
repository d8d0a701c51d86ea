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
V_APPROACH = 0.01          # rad/s: the still_* scenarios' approach (2.5 mm/s)
SURFACE = 0.3              # rad
GAP = 0.004                # rad before the surface at the start
INSIDE = 0.01              # rad: the reference stops this far inside the surface
MOTION_START = 1.0         # s: the surface starts moving (or its stiffness ramping) then
RAMP = (3000.0, 30000.0, 4.0)   # from, to [N/m], half-period [s]: up for 4 s, down for 4 s
RIPPLE_WINDOW = 2.0        # s at the end of a run


def force_max(force: str) -> float:
    """The largest desired force of a ``FORCES`` entry [Nm]."""
    f = FORCES[force]
    return float(f) if not isinstance(f, dict) else f['offset'] + f['amplitude']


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
        spec = MOTIONS[self.motion]
        if spec is None:
            return 3.0
        return MOTION_START + max(4.0, 1.0 / spec[1])

    def as_dict(self) -> Dict[str, Any]:
        return {'name': self.name, 'motion': self.motion, 'stiffness': self.stiffness,
                'force': self.force, 'approach': self.approach}


def cells() -> List[Cell]:
    """The whole grid: 5 stiffnesses x 4 motions + the ramp row, x 3 forces x 2 approaches."""
    envs = [(m, k) for m in MOTIONS if m != 'ramp' for k in STIFFNESS] + [('ramp', None)]
    return [Cell(m, k, f, a) for (m, k), f, a in itertools.product(envs, FORCES, APPROACH)]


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


def document(cell: Cell) -> Dict[str, Any]:
    """The cell as a scenario document (before ``_defaults.yaml`` is merged under it)."""
    speed = V_APPROACH * APPROACH[cell.approach]
    q0 = SURFACE - GAP
    reach = GAP + INSIDE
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
    T = cell.duration
    return {
        'name': cell.name, 'title': f'sweep cell {cell.name}', 'section': 'sweep',
        'duration': T, 'q0': q0,
        'reference': {'type': 'ramp', 'start': 0.0, 'initial': q0, 'slope': speed,
                      'end': reach / speed},
        'desired_force': FORCES[cell.force], 'environment': env,
        # the grid measures the force laws: a collision flagged on a cell (there is none to
        # flag: each one is a false collision, scored as such) must not also stop the law
        # and corrupt its tracking figures, so the reaction is ignore (log only)
        'nodes': {'impedance_controller': {'collision_reaction': 'ignore'}},
        'metrics': {
            'mean_abs_ef': {}, 'overshoot': {}, 'peak_force': {}, 'contact_lost': {},
            'onset_overshoot': {'type': 'overshoot', 'window': [0.0, MOTION_START]},
            'ripple_rms': {'window': [T - RIPPLE_WINDOW, T]}},
        'targets': {}}


def scenario(cell: Cell, ours: Optional[Dict[str, Dict[str, Any]]] = None) -> Scenario:
    """The cell as a validated scenario (``_defaults.yaml`` merged under it); ``ours``:
    ``{node: {param: value}}`` set on our variant only (trying a tuning on the grid)."""
    from collab_joint_force.scenarios.library import read_yaml
    from collab_joint_force.scenarios.spec import DEFAULTS_FILE, FILES, merge_defaults, parse
    base = read_yaml(FILES / DEFAULTS_FILE) or {}
    doc = merge_defaults(document(cell), base)
    for node, params in (ours or {}).items():
        variant = doc['variants'][doc['ours']]
        variant[node] = {**variant.get(node, {}), **params}
    return parse(doc, f'sweep cell {cell.name}')
