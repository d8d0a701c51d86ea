"""The arm pressing a surface with the end-effector force law, in closed loop without messages
(issue 26, item 3), and the payload identification's experiment (item 1).

:class:`ArmForceLoop` steps the simulated arm (:class:`~collab_joint_force.arm.plant.ArmPlant`),
the n-joint observer cycle (``model: urdf``) and the single joint's controller cycle on the
flange's virtual joint (:class:`~collab_joint_force.arm.cartesian.NormalForceMap`), in the order
:class:`~collab_joint_force.core.closed_loop.ClosedLoop` keeps for the single joint: the
bridge's step, the driver's inputs, the observer's sample, the controller's cycle on the
virtual estimate, then the command through the inverse kinematics and the law's expectation
mapped back to the joints for the observer's collision residual.

:func:`press` builds it from the nodes' validated configurations for a press on the plane under
the flange and returns the series scored by the arm tests: the true normal force against the
desired one.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Dict, Optional, Sequence

import numpy as np

Profile = Callable[[float], float]


#: what :meth:`ArmForceLoop.step` returns, in order (the columns of :class:`ArmPress`)
COLUMNS = ('t', 'force', 'desired', 'estimate', 'phase', 'collision', 'link')


@dataclass(frozen=True)
class ArmPress:
    """A press's series on the period grid: ``t`` [s], the true normal ``force`` and the
    ``desired`` one [N], the law's ``estimate`` of it [N] (NaN without a cycle), the phase,
    the observer's ``collision`` flag (any joint) and the ``link`` it named (1-based, 0: none;
    the observer cycle's :class:`~collab_joint_force.core.observer.localize.LinkLocalizer`:
    :func:`~collab_joint_force.core.observer.localize.colliding_link` on the residual's
    increment since the collision's onset)."""

    t: np.ndarray
    force: np.ndarray
    desired: np.ndarray
    estimate: np.ndarray
    phase: np.ndarray
    collision: np.ndarray
    link: np.ndarray

    def contact_start(self, level: float = 0.05) -> float:
        """The first time the true force exceeds ``level`` of its target [s] (inf: never)."""
        idx = np.nonzero(self.force > level * np.nanmax(self.desired))[0]
        return float(self.t[idx[0]]) if idx.size else math.inf


class ArmForceLoop:
    """Plant, observer and the flange's force law in lockstep (module docstring)."""

    def __init__(self, plant: Any, observer: Any, controller: Any, rules: Dict[str, Any],
                 reaction: Any, fmap: Any, desired_force: Profile, reference: Profile,
                 period: float) -> None:
        from collab_joint_force.arm.force_cycle import ArmForceCycle
        self.plant, self.observer = plant, observer
        self.desired_force, self.reference, self.period = desired_force, reference, period
        self._out: list = []
        self._clock = 0.0
        self.control = ArmForceCycle(fmap.model, controller, rules, reaction,
                                     lambda: self._clock,
                                     lambda *out: self._out.append(out),
                                     normal=-fmap.u, posture=fmap.q0)
        self.fmap = self.control.fmap
        self.q_cmd = plant.q_cmd.copy()
        self.L = self.control.L

    def step(self) -> tuple:
        """One period: the :data:`COLUMNS` (NaN where the cycle had no estimate or output)."""
        plant, cyc = self.plant, self.control
        plant.step(self.period, self.q_cmd)
        m, truth = plant.measure(), plant.truth()
        ns = int(round(m.t * 1e9))
        t = ns * 1e-9
        self._clock = t
        fd = self.desired_force(t)
        cyc.joint_state(ns, t, m.position, m.velocity)
        cyc.desired_force(np.array([fd]))
        cyc.reference(np.array([self.reference(t) * self.L]))
        s = self.observer.sample(t, m.position, m.velocity, m.effort)
        if s.r is None or s.collision is None:
            return t, truth.force, fd, math.nan, math.nan, math.nan, math.nan
        col = float(s.collision.active.any())
        link = float(s.link)
        self._out.clear()
        cyc.estimate(ns, s.r)
        estimate = -float(cyc.fmap.u @ cyc.wrench[:3])
        if s.contact_changed:
            cyc.contact(s.contact)
        cyc.collision(ns, s.collision.active, s.collision.residual)
        if not self._out:
            return t, truth.force, fd, estimate, math.nan, col, link
        self.q_cmd, status, _key, expected, _wrench = self._out[-1]
        self.observer.expect(t, expected)
        return t, truth.force, fd, estimate, float(status.phase[0]), col, link


def press(duration: float, desired_force: Profile, stiffness: float = 10000.0,
          gap: float = 0.002, inside: float = 0.0025, motion: Any = 0.0,
          law: Optional[Dict[str, Any]] = None, speed: float = 0.01,
          pushes: Sequence[Any] = (), reference: Optional[Profile] = None) -> ArmPress:
    """A press (:func:`press_loop`, same arguments) run for ``duration`` [s]."""
    loop = press_loop(desired_force, stiffness, gap, inside, motion, law, speed, pushes,
                      reference)
    rows = np.array([loop.step() for _ in range(int(round(duration / 0.002)))])
    return ArmPress(*rows.T)


def press_loop(desired_force: Profile, stiffness: float = 10000.0, gap: float = 0.002,
               inside: float = 0.0025, motion: Any = 0.0,
               law: Optional[Dict[str, Any]] = None, speed: float = 0.01,
               pushes: Sequence[Any] = (), reference: Optional[Profile] = None
               ) -> ArmForceLoop:
    """The loop of a press on the plane ``gap`` [m] under the flange at the arm's ready
    posture, to be stepped by the caller: the
    reference ramps at ``speed`` [rad/s of the virtual joint] to ``inside`` [m] beyond the plane
    (the single joint's sweep cells' approach, 2.5 mm/s at 1x), ``stiffness`` [N/m] (0: no
    plane), ``motion`` the plane's profile spec along its normal [m]; ``law``: controller
    parameters over the node's defaults (``variant: constant`` for the baseline);
    ``pushes``: :class:`~collab_joint_force.arm.plant.LinkPush` on the simulated arm;
    ``reference``: the virtual joint's reference [rad] in place of the ramp."""
    from collab_joint_force.arm.cartesian import NormalForceMap
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf, READY
    from collab_joint_force.arm.plant import ArmPlant, PlaneSurface
    from collab_joint_force.arm.urdf import UrdfModel
    from collab_joint_force.params import node_config
    from collab_joint_force.schemas import impedance_controller as ic, observer as ob
    urdf = panda_urdf()
    model = UrdfModel(urdf)
    x0, _ = model.ee_pose(np.array(READY))
    surface = PlaneSurface(point=(x0[0], x0[1], x0[2] - gap), stiffness=stiffness,
                           motion=motion) if stiffness > 0.0 else None
    plant = ArmPlant(urdf, READY, surface=surface)
    plant.pushes = list(pushes)
    ocfg = node_config(ob.SCHEMA, ob.validate, {
        'model': 'urdf', 'robot_description': urdf, 'joint_names': list(JOINT_NAMES)})
    ccfg = node_config(ic.SCHEMA, ic.validate, dict(law or {}))
    fmap = NormalForceMap(model, READY, length=ccfg['link_length'])
    L = fmap.L
    reach = (gap + inside) / L

    def ramp(t: float) -> float:
        return min(speed * t, reach)

    return ArmForceLoop(plant, ob.build_cycle(ocfg), ic.build_controller(ccfg), ccfg,
                        ic.reaction_config(ccfg), fmap, desired_force, reference or ramp,
                        0.002)


@dataclass(frozen=True)
class PayloadRun:
    """:func:`payload_experiment`'s result: the identified ``payload`` (None: refused), the
    estimate's RMS error per joint [Nm] ``before`` (nominal model) and ``after`` (identified;
    None when refused) and, after, the worst joint's ``peak`` error [Nm] and the time the
    contact flag was up, ``false_contact_s`` [s] (no external force is applied)."""

    payload: Any
    before: np.ndarray
    after: Optional[np.ndarray]
    peak: float
    false_contact_s: float


def payload_experiment(seconds: float, payload: float = 1.0,
                       com: Sequence[float] = (0.0, 0.0, 0.05),
                       check_seconds: Optional[float] = None) -> PayloadRun:
    """The simulated arm carrying ``payload`` [kg] at ``com`` [m] beyond the flange, unknown
    to the observer, moved slowly through several postures for ``seconds``; the payload fitted
    to the nominal observer's residual (:mod:`collab_joint_force.arm.payload`), then the same
    motion for ``check_seconds`` (default ``seconds``) with the identified model."""
    from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf, READY
    from collab_joint_force.arm.payload import PayloadFit, SETTLE
    from collab_joint_force.arm.plant import ArmPlant
    from collab_joint_force.arm.urdf import UrdfModel
    from collab_joint_force.params import defaults
    from collab_joint_force.schemas import observer as ob
    nominal_urdf = panda_urdf()
    heavy = panda_urdf(payload=payload, payload_com=com)
    amp = np.array([0.4, 0.3, 0.4, 0.3, 0.8, 0.5, 0.8])
    w = np.array([0.5, 0.7, 0.6, 0.8, 0.9, 1.1, 1.3])

    def run(model: Any, duration: float, fit: Any = None) -> tuple:
        cfg = defaults(ob.SCHEMA)
        cfg.update(model='urdf', robot_description=nominal_urdf, joint_names=list(JOINT_NAMES))
        cycle = ob.build_cycle(cfg)
        cycle.observer.set_model(model)
        plant, errs, flagged = ArmPlant(heavy, READY), [], 0
        for k in range(1, int(round(duration / 0.002)) + 1):
            t = k * 0.002
            plant.step(0.002, np.array(READY) + amp * np.sin(w * t))
            m = plant.measure()
            s = cycle.sample(m.t, m.position, m.velocity, m.effort)
            if t > SETTLE:
                errs.append(s.r - plant.truth().tau_ext)
                flagged += bool(s.contact)
                if fit is not None:
                    fit.add(m.position, s.r)
        e = np.array(errs)
        return np.sqrt((e ** 2).mean(axis=0)), float(np.abs(e).max()), flagged * 0.002

    nominal = UrdfModel(nominal_urdf)
    fit = PayloadFit(nominal)
    before = run(nominal, seconds, fit)[0]
    p = fit.solve()
    if p is None:
        return PayloadRun(None, before, None, math.nan, math.nan)
    after, peak, flagged = run(nominal.with_payload(p.mass, p.com),
                               seconds if check_seconds is None else check_seconds)
    return PayloadRun(p, before, after, peak, flagged)
