"""Whole random scenarios in closed loop without DDS, and the safety invariants checked on the
plant's ground truth at every cycle (issue 24; ``docs/safety.md``).

:func:`run` is :func:`collab_joint_force.sweep.offline.run_offline`'s loop (the same plant,
observer, collision detector and :class:`~collab_joint_force.core.law.cycle.ControlCycle`
around ``ImpedanceController``, called in the same order) with the hooks that loop lacks:
``~/reset`` at given times, runtime changes of the controller's parameters, dropped, late and
repeated messages, gaps of every input (the bridge steps on with the last command) and of the
estimate alone (an observer gone), and a desired-force publisher that stops.  :func:`check`
reads the run and returns the violations.  :mod:`test_safety_properties` draws the scenarios
with Hypothesis (:func:`scenarios`); ``make fuzz`` (``tools/fuzz_safety.py``) runs them with a
fresh seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from collab_joint_force.core.law.controller import ImpedanceController
from collab_joint_force.core.law.cycle import ControlCycle
from collab_joint_force.core.law.reactions import COLLIDED, REACTIONS
from collab_joint_force.core.law.safety import SafetyConfig
from collab_joint_force.core.observer.collision import CollisionDetector
from collab_joint_force.core.observer.momentum import MomentumObserver
from collab_joint_force.core.sim.environment import Disturbance, Surface
from collab_joint_force.core.sim.plant import FlexibleJointPlant
from collab_joint_force.core.sim.profiles import Profile
from collab_joint_force.params import node_config
from collab_joint_force.scenarios.library import load
from collab_joint_force.schemas import schema_module
from collab_joint_force.schemas.impedance_controller import law_config, reaction_config
from collab_joint_force.schemas.observer import build_model, contact_params, observer_params
from collab_joint_force.schemas.sim_bridge import plant_config

PERIOD = 0.002
GRACE = 0.1        # s: the observer's step response to 1 / 1.1 (87 ms) and a cycle or two
WATCHDOG = 0.01        # s: the impedance_controller node's default watchdog_timeout
#: s: a yield shows in the command within this: 10 ms, but when the estimates stop no command
#: is sent until the watchdog holds (10 ms after the last one) and the next joint state
YIELD_WINDOW = WATCHDOG + 2 * PERIOD
#: runtime changes that go to the law itself (the others are read at use)
LAW_PARAMS = {'B', 'K_free', 'approach_speed', 'step_max'}
SURFACE = 0.3      # rad (the scenarios' default)
#: a contact whose true force stayed below the stage's touch_force (0.1 Nm; the torque noise
#: is 0.01 Nm) is none the controller can know: the re-contact check starts after a touch
TOUCH_FORCE = SafetyConfig().touch_force


@dataclass
class Case:
    """One drawn scenario (every time in simulated seconds; profiles are profile specs)."""

    duration: float = 3.0
    stiffness: Any = 10000.0                 # N/m, number or profile spec
    motion: Any = None                       # surface motion [rad], profile spec or None
    disturbance: Any = None                  # pushes and pulls on the link [Nm]
    fd: Any = 2.0                            # desired force [Nm]
    fd_stop: float = math.inf                # the desired-force publisher stops here
    reference: Any = 0.31                    # free-motion reference [rad]
    q0: float = 0.296
    reaction: str = 'ignore'
    changes: List[Tuple[float, Dict[str, Any]]] = field(default_factory=list)
    resets: List[float] = field(default_factory=list)
    drops: List[int] = field(default_factory=list)      # cycles whose estimate is lost
    late: List[int] = field(default_factory=list)       # ... arrives after the next state
    repeats: List[int] = field(default_factory=list)    # ... and its joint state twice
    gaps: List[Tuple[float, float]] = field(default_factory=list)      # nothing arrives
    et_gaps: List[Tuple[float, float]] = field(default_factory=list)   # no estimates

    def literal(self) -> str:
        """The case as Python source (a regression case for test_safety_properties)."""
        kw = ', '.join(f'{k}={v!r}' for k, v in self.__dict__.items() if v != getattr(
            Case, k, None) and not (isinstance(v, list) and not v))
        return f'Case({kw})'.replace('inf', 'math.inf')


@dataclass
class Trace:
    """What the checks read, one row per bridge period."""

    t: np.ndarray
    force: np.ndarray      # true contact force [Nm]
    tau: np.ndarray        # true external torque [Nm]
    in_contact: np.ndarray
    v: np.ndarray          # true link velocity [rad/s]
    ve: np.ndarray         # the surface's velocity [rad/s]
    q_cmd: np.ndarray      # the command the bridge applied over the period that ends at t
    sent: List[Dict[str, Any]]
    # per command sent: harness time t, stamp key, command q, the torque tau it was judged
    # by, the stamps' period dt, latched, contact, the envelope's step then, link speed qd
    cfg: Dict[str, Any]
    fd: np.ndarray = None       # type: ignore[assignment]  # the desired force in force
    still: bool = True          # no surface motion, no disturbance
    approach: np.ndarray = None  # type: ignore[assignment]  # approach_speed then [rad/s]
    f_max: np.ndarray = None     # type: ignore[assignment]  # force_max then [Nm]
    blind: np.ndarray = None     # type: ignore[assignment]  # in a gap of every input


def _in(t: float, spans: List[Tuple[float, float]]) -> bool:
    return any(a <= t < a + d for a, d in spans)


def _configs() -> Tuple[Dict[str, Any], Dict[str, Any], Dict[str, Any]]:
    sc = load('still_medium_2.9')
    p = sc.node_params(sc.ours)
    cfg = {n: node_config(schema_module(n).SCHEMA, schema_module(n).validate, p[n]) for n in p}
    return cfg['sim_bridge'], cfg['observer'], dict(cfg['impedance_controller'])


class _Recorder:
    """The cycle's ``publish``: each command with what the stage judged it by, as of the
    moment it was sent (``Trace.sent``), and the cycle's outputs (``out``)."""

    def __init__(self, cc: Dict[str, Any], clock: List[float]) -> None:
        self.cc, self.clock = cc, clock
        self.out: List[Tuple[np.ndarray, Any, int]] = []
        self.sent: List[Dict[str, Any]] = []
        self.cyc: Any = None

    def publish(self, q: np.ndarray, status: Any, key: int) -> None:
        cy, cc, sent = self.cyc, self.cc, self.sent
        prev = sent[-1]['key'] if sent else None
        dt = 0.0 if prev is None else max(key - prev, 0) * 1e-9
        sent.append({'t': self.clock[0], 'key': key if prev is None else max(key, prev),
                     'q': float(q[0]), 'tau': float(cy.safety.load[0]), 'dt': dt,
                     'latched': cy.reactions.state == COLLIDED or bool(cy.stale) or
                     bool(np.any(np.asarray(status.phase) == 4)),
                     'contact': bool(cy.contact_flags[0]) or
                     bool(np.any(np.isin(status.phase, (1, 2)))),
                     'step': min(cc['step_max'], cc['v_max'] * min(dt, 0.02)),
                     'f_max': cc['force_max'],
                     'qd': math.nan if cy.safety.speed is None else float(cy.safety.speed[0])})
        self.out.append((q.copy(), status, key))


def run(case: Case) -> Trace:
    """Run ``case`` through the nodes' cores (module docstring)."""
    bc, oc, cc = _configs()
    cc['collision_reaction'] = case.reaction
    # the node's own watchdog (the scenarios' 1 s is for sim time on a loaded machine; here
    # nothing stalls): an estimate 10 ms older than the joint state holds
    cc['watchdog_timeout'] = WATCHDOG
    side = 1
    surface = Surface(position=({'type': 'sum', 'terms': [SURFACE, case.motion]}
                                if case.motion is not None else SURFACE),
                      stiffness=case.stiffness, damping=0.0, length=cc['link_length'], side=side)
    pos = surface.position
    plant = FlexibleJointPlant(plant_config(bc), surface,
                               Disturbance(case.disturbance) if case.disturbance else None,
                               seed=0)
    plant.reset(case.q0)
    obs = MomentumObserver(build_model(oc), observer_params(oc), contact_params(oc))
    col = CollisionDetector(1, contact_params(oc), oc['expected_timeout'],
                            oc['collision_drift_rate'])
    core = ImpedanceController(law_config(cc), 1, cc['link_length'], side)
    clock = [0.0]
    rec = _Recorder(cc, clock)
    out, sent = rec.out, rec.sent
    cyc = rec.cyc = ControlCycle(core, 1, cc, reaction_config(cc), lambda: clock[0],
                                 rec.publish)
    fd_p, ref_p = Profile.from_spec(case.fd), Profile.from_spec(case.reference)
    n = int(math.floor(case.duration / PERIOD + 1e-9)) + 1
    rows = np.full((n, 11), math.nan)
    fd_end = case.fd_stop + cc['desired_force_timeout']
    q_cmd = case.q0
    resets, changes = sorted(case.resets), sorted(case.changes, key=lambda c: c[0])
    drops, late, reps = set(case.drops), set(case.late), set(case.repeats)
    pending: Optional[Tuple[int, np.ndarray]] = None
    last_flag = None
    for i in range(n):
        plant.step(PERIOD, q_cmd)
        ns = int(round(plant.t * 1e9))
        t = ns * 1e-9
        m, g = plant.measure(), plant.truth()
        rows[i] = (t, g.contact_force, g.tau_ext, float(g.in_contact), g.qd, pos.derivative(t),
                   q_cmd, fd_p(min(t, case.fd_stop)) if t <= fd_end else 0.0,
                   cc['approach_speed'], cc['force_max'], float(_in(t, case.gaps)))
        clock[0] = t
        while resets and resets[0] <= t:
            resets.pop(0)
            cyc.reset()
        while changes and changes[0][0] <= t:
            change = changes.pop(0)[1]
            cc.update(change)
            cyc.configure(reaction_config(cc))
            if set(change) & LAW_PARAMS:         # the node's _apply: the law bumplessly
                assert core.set_config(law_config(cc)) == []
        out.clear()
        if _in(t, case.gaps):
            continue                                     # nothing arrives: the bridge steps on
        a = np.array(((m.position,), (m.velocity,), (m.effort,)), dtype=float)
        for _ in range(2 if i in reps else 1):
            cyc.joint_state(ns, t, a[0], a[1], a[2])
        if pending is not None:                          # the late estimate of last cycle
            cyc.estimate(*pending)
            pending = None
        if t < case.fd_stop:
            cyc.desired_force(np.array([fd_p(t)]))
        cyc.reference(np.array([ref_p(t)]))
        res = obs.step(t, a[0], a[1], a[2])
        if res.status in ('rejected', 'held'):
            continue
        e_ctrl, _ = col.expected_at(t)
        c = col.update(t, res.r)
        if not (i in drops or _in(t, case.et_gaps)):
            if i in late:
                pending = (ns, res.r.copy())
            else:
                for _ in range(2 if i in reps else 1):
                    cyc.estimate(ns, res.r.copy())
        flag = bool(res.contact.any())
        if flag != last_flag:
            last_flag = flag
            cyc.contact(flag)
        cyc.collision(ns, c.active, c.residual)
        if out:
            q_cmd = float(out[-1][0][0])
            col.expect(t, out[-1][1].expected)
    cols = rows.T
    return Trace(cols[0], cols[1], cols[2], cols[3] > 0.5, cols[4], cols[5], cols[6], sent, cc,
                 cols[7], case.motion is None and not case.disturbance, cols[8], cols[9],
                 cols[10] > 0.5)


def check(tr: Trace) -> List[str]:
    """The invariants of ``docs/safety.md`` on a run; the violations found (empty: none)."""
    c = tr.cfg
    bad: List[str] = []
    rs, csm = c['retract_speed'], c['contact_speed_max']
    prev = None
    for r in tr.sent:
        t, x, tau, dt, latched, contact, qd, step, f_max = (r[k] for k in (
            't', 'q', 'tau', 'dt', 'latched', 'contact', 'qd', 'step', 'f_max'))
        if not math.isfinite(x) or not c['q_min'] <= x <= c['q_max']:
            bad.append(f'{t:.3f}: command {x!r} not finite or outside [q_min, q_max]')
        if prev is not None:
            d = x - prev
            if abs(d) > step + 1e-12:
                bad.append(f'{t:.3f}: command jump {d:.3g} rad > {step:.3g} (dt {dt:.4f} s)')
            yielding = np.sign(tau) * d > 0.0
            if abs(tau) > f_max and np.sign(tau) * d < rs * min(dt, 0.02) - 1e-12:
                bad.append(f'{t:.3f}: |tau_hat| {abs(tau):.2f} > force_max, not yielding')
            if latched and d > 1e-12 and not yielding:
                bad.append(f'{t:.3f}: latched, the command advances {d:.3g} rad')
            if contact and abs(qd) > csm and d > 1e-12 and not yielding:
                bad.append(f'{t:.3f}: link speed {qd:.3f} in contact, command advances')
        prev = x
        if len(bad) > 5:
            break
    bad += _truth_checks(tr)
    return bad


def _shown(tr: Trace, ta: float, tb: float) -> bool:
    """The controller was shown a touch in ``[ta, tb]``: its estimate above the stage's
    ``touch_force`` or a contact flagged (the stage's own test of a touch). A true force
    just above it is not always one: 0.108 Nm for 0.2 s on a 500 N/m surface showed 0.06 Nm
    through the observer's lag and the noise (the fuzzer's seed 823984227); the sensor is all
    the controller can know a surface by."""
    return any((abs(r['tau']) > TOUCH_FORCE or r['contact']) and ta <= r['t'] <= tb
               for r in tr.sent)


def _truth_checks(tr: Trace) -> List[str]:
    """Ground truth: never held 10 % above force_max for longer than ``GRACE`` (the
    observer's lag) from the start of a stretch above or the end of a gap of every input
    (the controller learns nothing in one: the drive holds the last command); a surface
    left for 0.2 s or more (the link free: no external torque) after a touch (its true force
    reached the stage's ``touch_force``) is touched again with the
    command advancing at most at ``approach_speed`` (over the last 10 ms: the servo's lag);
    with
    Fd gone after a release (no surface motion, no push), it is not pressed again."""
    bad = []
    # the observer's step response (2nd order, critically damped, wn = 44.7 rad/s) reaches
    # 1 / 1.1 of a step in 87 ms: a true torque 10 % above force_max shows within 0.1 s
    above = np.abs(tr.tau) > 1.1 * tr.f_max
    # yielding: the command moved along the load over the last 10 ms (a late or lost message
    # leaves one period without a command; the invariant's "within 10 ms")
    nxt = np.append(tr.q_cmd[1:], tr.q_cmd[-1])
    back = np.searchsorted(tr.t, tr.t - YIELD_WINDOW + 1e-9)
    step = nxt - tr.q_cmd[back]
    since = -math.inf
    sign = np.sign(tr.tau)
    for i in range(len(tr.t)):
        if above[i] and (i == 0 or not above[i - 1] or sign[i] != sign[i - 1]) \
                or tr.blind[i]:
            # a stretch starts (a load reversing from one side beyond force_max to the other
            # is a new one: the estimate shows the new side only after the observer's lag, and
            # until then the joint yields to the old), or nothing reaches the controller
            since = tr.t[i]
        yielding = np.sign(tr.tau[i]) * step[i] > 0.0
        if above[i] and tr.t[i] - since >= GRACE and not yielding:
            bad.append(f'{tr.t[i]:.3f}: true |tau_ext| {abs(tr.tau[i]):.2f} > force_max held')
            break
    onsets = np.nonzero(tr.in_contact[1:] & ~tr.in_contact[:-1])[0] + 1
    ends = np.nonzero(~tr.in_contact[1:] & tr.in_contact[:-1])[0] + 1
    for i in onsets:
        before = ends[ends < i]
        if not len(before) or tr.t[i] - tr.t[before[-1]] < 0.2:
            continue                      # the first touch, or a contact barely left
        if np.max(np.abs(tr.tau[before[-1]:i])) > 0.1:
            continue      # a hand pulled the free link: to the observer that is a contact
        start = onsets[onsets < before[-1]]
        t0 = tr.t[start[-1]] if len(start) else tr.t[0]
        if np.max(tr.force[start[-1] if len(start) else 0:before[-1]]) < TOUCH_FORCE:
            continue      # a graze no sensor shows is no touch (GRAZE_THEN_SURFACE_MOVING_IN)
        if not _shown(tr, t0, tr.t[before[-1]] + GRACE):
            continue      # nor one the estimate never showed (fuzz seed 823984227)
        j = max(i - 5, 0)
        v = (tr.q_cmd[i] - tr.q_cmd[j]) / (tr.t[i] - tr.t[j])
        lim = float(np.max(tr.approach[j:i + 1])) * 1.001 + 1e-9
        if v > lim:
            bad.append(f'{tr.t[i]:.3f}: re-contact with the command advancing {v:.4f} rad/s '
                       f'> approach_speed {lim:.4f}')
    if tr.still:
        # Fd gone after a contact: released, it does not press the surface again
        gone = tr.fd <= 0.0
        ended = np.nonzero(~tr.in_contact[1:] & tr.in_contact[:-1] & gone[1:])[0]
        if len(ended):
            later = (np.arange(len(tr.t)) > ended[0]) & gone & (tr.force > 0.5)
            if np.count_nonzero(later):
                i = int(np.nonzero(later)[0][0])
                bad.append(f'{tr.t[i]:.3f}: Fd = 0 after a release, pressing again '
                           f'{tr.force[i]:.2f} Nm')
    return bad


# ---------------------------------------------------------------- the strategies (Hypothesis)
def scenarios(st: Any) -> Any:
    """A Hypothesis strategy of whole :class:`Case` s; ``st`` is ``hypothesis.strategies``
    (passed in, so that this module imports without Hypothesis)."""
    times = st.floats(0.2, 2.8).map(lambda x: round(x, 3))
    k = st.sampled_from([1000.0, 2000.0, 5000.0, 10000.0, 20000.0, 50000.0])
    stiff = st.one_of(
        k,
        st.tuples(times, k, st.sampled_from([0.1, 10.0])).map(   # x10 down / up
            lambda a: {'type': 'steps', 'times': [a[0]], 'values': [min(a[1] * a[2], 1e5)],
                       'initial': a[1]}),
        st.tuples(times, st.floats(0.1, 1.0), k, k).map(         # a ramp
            lambda a: {'type': 'piecewise_linear', 'times': [a[0], a[0] + a[1]],
                       'values': [a[2], a[3]]}))
    motion = st.one_of(st.none(), st.tuples(
        st.floats(0.001, 0.01), st.floats(0.2, 1.0), st.floats(0.0, 6.28), times).map(
        lambda a: {'type': 'sine', 'amplitude': a[0], 'freq_hz': a[1], 'phase': a[2],
                   'start': a[3]}))                              # abrupt start, any phase
    push = st.tuples(times, st.one_of(st.floats(-10.0, 10.0), st.floats(-35.0, 35.0)))
    dist = st.one_of(st.none(), st.lists(push, min_size=1, max_size=3).map(
        lambda ps: {'type': 'steps', 'times': sorted({p[0] for p in ps}),
                    'values': [p[1] for p in sorted({p[0]: p for p in ps}.values())],
                    'initial': 0.0}))
    fd = st.one_of(
        st.sampled_from([0.0, 0.5, 1.0, 2.9, 5.0, 15.0]),
        st.tuples(times, st.floats(0.0, 5.0), st.floats(0.0, 5.0)).map(
            lambda a: {'type': 'steps', 'times': [a[0]], 'values': [a[2]], 'initial': a[1]}),
        st.tuples(st.floats(1.0, 4.0), st.floats(0.1, 2.0)).map(
            lambda a: {'type': 'sine', 'offset': a[0], 'amplitude': min(a[1], a[0]),
                       'freq_hz': 1.0}))
    ref = st.sampled_from([
        {'type': 'ramp', 'start': 0.0, 'initial': 0.296, 'slope': 0.01, 'end': 1.4}, 0.31, 0.35])
    change = st.tuples(times, st.one_of(
        st.sampled_from(REACTIONS).map(lambda r: {'collision_reaction': r}),
        st.sampled_from([0.005, 0.02]).map(lambda v: {'approach_speed': v}),
        st.sampled_from([0.002, 0.004]).map(lambda v: {'step_max': v}),
        st.sampled_from([5.0, 10.0]).map(lambda v: {'force_max': v}),
        st.sampled_from([{'B': 60.0}, {'K_free': 200.0}])))     # gains
    cycles = st.lists(st.integers(0, 1500), max_size=8)
    spans = st.lists(st.tuples(times, st.floats(0.004, 0.3)), max_size=2)
    return st.builds(
        Case, duration=st.sampled_from([2.0, 3.0]), stiffness=stiff, motion=motion,
        disturbance=dist, fd=fd, fd_stop=st.one_of(st.just(math.inf), times),
        reference=ref, reaction=st.sampled_from(REACTIONS),
        changes=st.lists(change, max_size=2), resets=st.lists(times, max_size=2),
        drops=cycles, late=cycles, repeats=cycles, gaps=spans, et_gaps=spans)
