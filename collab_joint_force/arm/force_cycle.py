"""The end-effector force law's cycle on n joints: the single joint's input rules and law on
the flange's virtual joint, for the node, the offline loop and the demo alike (issue 26,
item 3).

:class:`ArmForceCycle` takes the arm's inputs joint by joint, as
:class:`~collab_joint_force.core.law.cycle.ControlCycle` takes the single joint's (the
same method names and arguments, so the controller's message decoder
:class:`~collab_joint_force.schemas.impedance_controller.ControllerInputs` feeds either), maps
them onto the virtual joint of :class:`~collab_joint_force.arm.cartesian.NormalForceMap` and
hands them to one ``ControlCycle`` with ``n = 1``:

    theta, theta' = u . (x(q) - p_ref) / L,  u . J_v q' / L       (joint states)
    tau_v = L u . W,   W = (J J^T + lambda^2 I)^-1 J r             (the estimate r, the residual)

The pairing by stamp, the watchdog, the resume, the reactions and the final safety stage are
the ``ControlCycle``'s, unchanged; its command ``theta_c`` becomes the seven joint commands
(one damped least-squares IK step from the previous command, the posture held in the null
space) and the law's expected external torque ``tau_e`` the joints' ``J_v^T u tau_e / L``.
The map is made at the first joint state (its posture is the reference pose) unless given.

The desired force is the normal force [N] (``F_d L`` to the law), the reference the flange's
distance along the pressing direction [m] from the reference pose (``d / L`` to the law).
The joints' measured torque is not passed to the virtual joint (the law's surface estimate and
a stale estimate's hold then use the estimate alone).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Mapping, Optional, Sequence

import numpy as np

from collab_joint_force.core.law.cycle import ControlCycle

from .cartesian import NormalForceMap
from .urdf import UrdfModel

#: publish(q_cmd (n,) [rad], status (the law's, virtual joint), stamp ns or None,
#: expected (n,) [Nm], wrench (6,) [N, N m] of the last estimate)
ArmPublish = Callable[[np.ndarray, Any, Optional[int], np.ndarray, np.ndarray], None]


def _quiet(*_args: Any) -> None:
    return None


class ArmForceCycle:
    """The virtual joint's ``ControlCycle`` behind the arm's joint-space inputs (module
    docstring). ``core`` the law for one joint, ``params`` and ``reaction`` as
    ``ControlCycle`` takes them; ``normal`` the surface's outward normal (base axes),
    ``posture`` the reference pose (None: the first joint state's)."""

    def __init__(self, model: UrdfModel, core: Any, params: Mapping[str, Any], reaction: Any,
                 now: Callable[[], float], publish: ArmPublish,
                 reject: Callable[[str], None] = _quiet,
                 transition: Callable[[str, str], None] = _quiet,
                 normal: Sequence[float] = (0.0, 0.0, 1.0),
                 posture: Optional[Sequence[float]] = None) -> None:
        self.model, self.params, self.publish = model, params, publish
        self.normal = tuple(float(v) for v in normal)
        self.L = float(params['link_length'])
        self.n = len(model.q_lower)
        self.cyc = ControlCycle(core, 1, params, reaction, now, self._emit, reject, transition)
        self.fmap: Optional[NormalForceMap] = None
        if posture is not None:
            self._make_map(np.asarray(posture, dtype=float))
        self._q: Dict[int, np.ndarray] = {}         # stamp ns -> joint angles, the last few
        self._r: Dict[int, np.ndarray] = {}         # estimates waiting for their joint state
        self._q_last: Optional[np.ndarray] = None
        self.wrench = np.full(6, np.nan)            # of the last estimate

    def _make_map(self, q0: np.ndarray) -> None:
        self.fmap = NormalForceMap(self.model, q0, normal=self.normal, length=self.L)

    # ---------------------------------------------------------------- inputs
    def joint_state(self, key: int, t: float, q: np.ndarray, qd: np.ndarray,
                    effort: Optional[np.ndarray] = None) -> None:
        """A valid joint state of the n joints stamped ``key`` [ns]; ``effort`` unused."""
        if self.fmap is None:
            self._make_map(np.asarray(q, dtype=float))
        q = np.asarray(q, dtype=float)
        self._q[key] = q
        self._q_last = q
        if len(self._q) > 8:
            del self._q[next(iter(self._q))]
        theta, theta_d = self.fmap.virtual_state(q, np.asarray(qd, dtype=float))
        self.cyc.joint_state(key, t, np.array([theta]), np.array([theta_d]))
        waiting = self._r.pop(key, None)
        if waiting is not None:
            self.estimate(key, waiting)

    def estimate(self, key: int, tau: np.ndarray) -> None:
        """The observer's external torque estimate of the n joints stamped ``key`` [ns]."""
        q = self._q.get(key)
        if q is None:     # its joint state comes later: paired then
            self._r[key] = np.asarray(tau, dtype=float)
            if len(self._r) > 8:
                del self._r[next(iter(self._r))]
            return
        self.wrench = self.fmap.wrench(q, tau)
        self.cyc.estimate(key, np.array([self.L * float(self.fmap.u @ self.wrench[:3])]))

    def contact(self, flag: bool) -> None:
        """The observer's contact flag."""
        self.cyc.contact(flag)

    def collision(self, key_ns: int, active: np.ndarray, residual: np.ndarray) -> None:
        """The observer's collision state of the n joints: any joint active flags the virtual
        joint, whose residual is the joints' mapped as the estimate is."""
        q = self._q.get(key_ns, self._q_last)
        if q is None or self.fmap is None:
            return
        self.cyc.collision(key_ns, np.array([bool(np.any(active))]),
                           np.array([self.fmap.virtual_torque(q, residual)]))

    def desired_force(self, fd: np.ndarray) -> None:
        """The desired normal force [N] (one value)."""
        self.cyc.desired_force(np.asarray(fd, dtype=float) * self.L)

    def reference(self, d: np.ndarray) -> None:
        """The flange's reference distance along the pressing direction [m] (one value)."""
        self.cyc.reference(np.asarray(d, dtype=float) / self.L)

    def inputs_stale(self, reason: str) -> None:
        """As :meth:`ControlCycle.inputs_stale`."""
        self.cyc.inputs_stale(reason)

    def reset(self) -> str:
        """As :meth:`ControlCycle.reset`."""
        return self.cyc.reset()

    # ---------------------------------------------------------------- the cycle's state
    @property
    def started(self) -> bool:
        return self.cyc.started

    @property
    def stale(self) -> str:
        return self.cyc.stale

    @property
    def cycles(self) -> int:
        return self.cyc.cycles

    @property
    def holds(self) -> int:
        return self.cyc.holds

    @property
    def reactions(self) -> Any:
        return self.cyc.reactions

    def status_table(self, status: Any) -> np.ndarray:
        """The virtual joint's ``~/status`` values (:meth:`ControlCycle.status_table`)."""
        return self.cyc.status_table(status)

    # ---------------------------------------------------------------- output
    def _emit(self, theta_cmd: np.ndarray, status: Any, key: Optional[int]) -> None:
        q = self._q.get(key, self._q_last) if key is not None else self._q_last
        q_cmd = self.fmap.command(float(theta_cmd[0]), float(self.params['step_max']))
        expected = (self.fmap.joint_torque(q, float(status.expected[0])) if q is not None
                    else np.zeros(self.n))
        self.publish(q_cmd, status, key, expected, self.wrench)
