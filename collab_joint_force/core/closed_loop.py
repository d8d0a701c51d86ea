"""The one closed-loop stepper: the simulated joint, the observer and the controller in
lockstep, without messages (issue 22).

What the node runner (:mod:`collab_joint_force.scenarios.runner`: ``sim_bridge`` in lockstep,
``observer``, ``impedance_controller`` and the scenario's driver in one FIFO executor) does
with messages, :meth:`ClosedLoop.step` does with the same core objects in the same order, one
period ``T`` a step:

1. the bridge: ``plant.step(T, q_cmd)`` (the first period with ``q0`` as command); the joint
   state is stamped with the plant time rounded to the nanosecond, as ``sec_to_stamp`` does:
   ``ns = round(t 1e9)``, ``t = sec + nsec 1e-9``;
2. the driver: ``desired_force(t)`` and ``reference(t)`` reach the controller after the joint
   state and before the estimate of that cycle (the driver runs on ``/clock``);
3. the observer: :meth:`~.observer.cycle.ObserverCycle.sample` on the joint state (estimate,
   contact flag, collision against the controller's expectation of the previous cycle); a
   held or rejected sample publishes nothing, so no cycle runs and the servo keeps the last
   command;
4. the controller: :class:`~.law.cycle.ControlCycle` gets the estimate (the pair is complete:
   the law's cycle, or a reaction's command), then the contact flag when it changed (the
   observer publishes ``external_torque`` before ``contact``, so the change reaches the law
   one cycle later), then the collision state (after ``contact``: acted on from the next
   cycle, as live);
5. the command: the cycle's last output, clipped to the bridge's ``[q_min, q_max]``, is the
   next period's; its ``expected`` torque goes to :meth:`ObserverCycle.expect` for the next
   estimate (one cycle late, as over DDS).

The caller builds the parts from validated node configurations (``schemas.sim_bridge``,
``schemas.observer.build_cycle``, ``schemas.impedance_controller.build_controller`` and
``reaction_config``) and reads what each step did from :class:`LoopStep`
(:mod:`collab_joint_force.sweep.offline` turns the steps into the series a bag would give).
One joint (the simulated plant's), no clock, no parameter changes at run time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, List, Mapping, Optional, Tuple

import numpy as np

from .law.controller import ImpedanceController
from .law.cycle import ControlCycle
from .law.reactions import ReactionConfig
from .law.status import ImpedanceStatus
from .observer.cycle import ObserverCycle, ObserverSample
from .sim.plant import FlexibleJointPlant
from .sim.plant_config import GroundTruth

#: a scenario's input as a function of time [s] (the desired force [Nm], the reference [rad])
Profile = Callable[[float], float]


@dataclass(frozen=True)
class LoopStep:
    """What one period did: the stamp ``t`` [s] (``ns`` [ns]), the command ``q_cmd`` the plant
    ran this period [rad], the plant's ``truth``, the driver's ``fd`` [Nm] and ``ref`` [rad],
    the observer's ``sample``; when the controller published: its ``status`` and the
    reactions' state ``reaction`` (``STATES`` index) after the cycle, else None."""

    t: float
    ns: int
    q_cmd: float
    truth: GroundTruth
    fd: float
    ref: float
    sample: ObserverSample
    status: Optional[ImpedanceStatus]
    reaction: Optional[int]


class ClosedLoop:
    """Plant, observer cycle and controller in lockstep (module docstring).

    ``plant`` is reset to ``q0`` [rad], the first command; ``period`` [s] is the bridge's;
    ``q_min``, ``q_max`` [rad] its command limits; ``rules`` the controller's input-rule
    parameters by their node names and ``reaction`` its collision reactions (both as
    :class:`ControlCycle` takes them); ``desired_force``, ``reference`` the driver's inputs.
    """

    def __init__(self, plant: FlexibleJointPlant, observer: ObserverCycle,
                 controller: ImpedanceController, rules: Mapping[str, Any],
                 reaction: ReactionConfig, desired_force: Profile, reference: Profile, *,
                 q0: float, period: float, q_min: float, q_max: float) -> None:
        if observer.n != 1 or controller.n != 1:
            raise ValueError('the closed loop simulates one joint')
        self.plant, self.observer, self.controller = plant, observer, controller
        self.desired_force, self.reference = desired_force, reference
        self.period, self.q_min, self.q_max = float(period), q_min, q_max
        self._out: List[Tuple[np.ndarray, Any]] = []
        self._clock = 0.0
        self.control = ControlCycle(controller, 1, rules, reaction, self._now, self._publish)
        plant.reset(q0)
        self.q_cmd = float(q0)
        self.steps = 0

    def _now(self) -> float:
        return self._clock

    def _publish(self, q_cmd: np.ndarray, status: Any, _key: Optional[int]) -> None:
        self._out.append((q_cmd, status))

    @property
    def holds(self) -> int:
        """The controller's holds so far (``ControlCycle.holds``)."""
        return self.control.holds

    def step(self) -> LoopStep:
        """One period of the loop (module docstring, 1-5)."""
        plant, cyc = self.plant, self.control
        q_cmd = self.q_cmd
        plant.step(self.period, q_cmd)
        self.steps += 1
        ns = int(round(plant.t * 1e9))
        sec, nsec = divmod(ns, 1_000_000_000)
        t = sec + nsec * 1e-9
        m, truth = plant.measure(), plant.truth()
        self._clock = t
        fd, ref = self.desired_force(t), self.reference(t)
        a = np.array(((m.position,), (m.velocity,), (m.effort,)), dtype=float)
        cyc.joint_state(ns, t, a[0], a[1], a[2])   # the effort, for holds (safety stage)
        cyc.desired_force(np.array([fd], dtype=float))
        cyc.reference(np.array([ref], dtype=float))
        s = self.observer.sample(t, a[0], a[1], a[2])
        if s.r is None or s.collision is None:
            return LoopStep(t, ns, q_cmd, truth, fd, ref, s, None, None)
        out = self._out
        out.clear()     # a hold on the joint state alone (watchdog) is not what the servo gets
        cyc.estimate(ns, s.r)
        if s.contact_changed:
            cyc.contact(s.contact)
        cyc.collision(ns, s.collision.active, s.collision.residual)
        if not out:
            return LoopStep(t, ns, q_cmd, truth, fd, ref, s, None, None)
        q, status = out[-1]
        self.q_cmd = min(max(float(q[0]), self.q_min), self.q_max)
        self.observer.expect(t, status.expected)   # for the next estimate (one cycle late)
        return LoopStep(t, ns, q_cmd, truth, fd, ref, s, status, cyc.reactions.state)
