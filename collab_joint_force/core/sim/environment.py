"""Environment of the single joint: a unilateral contact surface and a disturbance torque.

Conventions of :mod:`collab_joint_force.core.dynamics`: ``q`` [rad], ``tau_ext`` acts on the
link, positive in +q [Nm].

Surface (paper Fig. 3, spring-damper environment of stiffness ``Kv``): the surface sits at joint
angle ``qe(t)`` [rad]; ``side = +1`` means it lies in the +q direction (the link touches it when
moving up through ``qe``), ``side = -1`` in the -q direction. With the link-end stiffness
``Kv(t)`` [N/m] and damping ``D`` [N s/m] at lever ``L`` [m] the joint-space quantities are

    K = Kv L^2 [Nm/rad],   Dj = D L^2 [Nm s/rad]                 (dynamics.stiffness_to_joint)
    penetration  p = side (q - qe)            [rad], > 0 inside the surface
    F = max(0, K p + Dj p')  if p > 0 else 0  [Nm]  (Kelvin-Voigt, never pulls)
    tau_ext = -side F                          [Nm]

``F`` is the contact force expressed as a joint torque, the unit of the controller's desired
force ``Fd`` (paper: ``Fd = Kv (qe - qc)``); the force at the link end is ``F / L`` [N].
A stiffness profile that can go below 0 is refused (``ValueError``).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Mapping, Optional

from collab_joint_force.core.dynamics import stiffness_to_joint
from .profiles import Profile, SpecLike


@dataclass(frozen=True)
class ContactState:
    """Contact at one instant.

    force [Nm] (>= 0, joint units), tau_ext [Nm] on the link (= -side force),
    penetration [rad] (> 0 inside, < 0 = gap), in_contact (penetration > 0),
    qe [rad] surface position, kv [N/m] link-end stiffness, k_joint [Nm/rad].
    """

    force: float
    tau_ext: float
    penetration: float
    in_contact: bool
    qe: float
    kv: float
    k_joint: float


class Surface:
    """Unilateral spring-damper surface (module docstring for the equations and units).

    position: qe(t) [rad] profile/spec/number; stiffness: Kv(t) [N/m at the link end];
    damping: D [N s/m at the link end] >= 0; length: lever L [m] > 0; side: +1 or -1.
    """

    def __init__(self, position: SpecLike = 0.0, stiffness: SpecLike = 10000.0,
                 damping: float = 0.0, length: float = 0.25, side: int = 1) -> None:
        self.position = Profile.from_spec(position)
        self.stiffness = Profile.from_spec(stiffness)
        for name, val in (('damping', damping), ('length', length)):
            if isinstance(val, bool) or not isinstance(val, numbers.Real) or \
                    not math.isfinite(val):
                raise ValueError(f'surface: {name} must be a finite number, got {val!r}')
        if damping < 0.0:
            raise ValueError(f'surface: damping must be >= 0 N s/m, got {damping}')
        if length <= 0.0:
            raise ValueError(f'surface: length must be > 0 m, got {length}')
        if side not in (1, -1) or isinstance(side, bool):
            raise ValueError(f'surface: side must be +1 or -1, got {side!r}')
        low = self.stiffness.min_bound()
        if low < 0.0:
            raise ValueError(f'surface: stiffness must be >= 0 N/m at every time (0 = no '
                             f'contact), the profile goes down to {low:g}')
        self.damping = float(damping)
        self.length = float(length)
        self.side = int(side)
        self._l2 = self.length ** 2
        self.d_joint = self.damping * self._l2
        self.kv_max = self.stiffness.max_abs()
        self.k_joint_max = stiffness_to_joint(self.kv_max, self.length)

    @staticmethod
    def from_spec(spec: Mapping[str, Any]) -> 'Surface':
        """Build from ``{'position', 'stiffness', 'damping', 'length', 'side'}`` (all optional)."""
        if not isinstance(spec, Mapping):
            raise ValueError(f'surface spec must be a dict, got {spec!r}')
        allowed = {'position', 'stiffness', 'damping', 'length', 'side'}
        extra = set(spec) - allowed
        if extra:
            raise ValueError(f'surface: unknown key(s) {sorted(extra)}; '
                             f'allowed: {sorted(allowed)}')
        return Surface(**spec)

    def joint_params(self, t: float) -> tuple[float, float, float, float]:
        """Fast path for the plant: (qe [rad], qe' [rad/s], K [Nm/rad], Dj [Nm s/rad]) at t."""
        kv = self.stiffness(t)
        return (self.position(t), self.position.derivative(t),
                (kv if kv > 0.0 else 0.0) * self._l2, self.d_joint)

    def force(self, t: float, q: float, qd: float) -> float:
        """Contact force magnitude F >= 0 [Nm, joint units] at (t, q [rad], q' [rad/s])."""
        return self.contact(t, q, qd).force

    def contact(self, t: float, q: float, qd: float) -> ContactState:
        """Full contact state at (t [s], q [rad], q' [rad/s])."""
        qe, qe_d, k, dj = self.joint_params(t)
        pen = self.side * (q - qe)
        f = 0.0
        if pen > 0.0:
            f = k * pen + dj * self.side * (qd - qe_d)
            f = f if f > 0.0 else 0.0
        kv = k / self._l2
        return ContactState(force=f, tau_ext=-self.side * f, penetration=pen,
                            in_contact=pen > 0.0, qe=qe, kv=kv, k_joint=k)


class Disturbance:
    """External disturbance torque d(t) [Nm] on the link, added to tau_ext (positive in +q).

    ``Disturbance({'type': 'paper_eq15'})`` is the paper's eq. 15.
    """

    def __init__(self, profile: SpecLike = 0.0) -> None:
        self.profile = Profile.from_spec(profile)

    def __call__(self, t: float) -> float:
        """Disturbance torque at t [Nm]."""
        return self.profile(t)

    @staticmethod
    def from_spec(spec: SpecLike) -> 'Disturbance':
        """Build from a profile spec (see :mod:`collab_joint_force.core.sim.profiles`)."""
        return Disturbance(spec)


def as_surface(surface: Optional[Any]) -> Optional[Surface]:
    """Accept None, a Surface or a surface spec dict."""
    if surface is None or isinstance(surface, Surface):
        return surface
    return Surface.from_spec(surface)


def as_disturbance(dist: Optional[Any]) -> Optional[Disturbance]:
    """Accept None, a Disturbance, a Profile or a profile spec."""
    if dist is None or isinstance(dist, Disturbance):
        return dist
    return Disturbance(dist)
