"""Rigid-body link dynamics M(q), C(q, q'), G(q) shared by the plant and the observers.

Conventions used everywhere in this package (paper eq. 1, link side):

    M(q) q'' + C(q, q') q' + G(q) = tau_j + tau_ext - tau_f

* ``q`` link angle [rad]; ``q = 0`` is the link horizontal, positive counter-clockwise,
  so gravity pulls toward ``-pi/2``.
* ``tau_j`` joint (transmission output) torque [Nm], what the bridge reports as effort.
* ``tau_ext`` external torque acting *on* the link [Nm], positive in the +q direction.
* ``tau_f`` link-side friction [Nm].
* ``C`` is chosen so that ``M' - 2 C`` is skew-symmetric, i.e. ``M' = C + C^T``
  (paper eq. 4), which is what the momentum observers need.

All models are vectorized over joints: they take and return numpy arrays of shape ``(n,)`` and
``(n, n)`` and never loop over joints in Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81  # m/s^2


class RigidBodyModel:
    """Interface: ``n`` joints and the three terms of paper eq. 1."""

    n: int = 1

    def inertia(self, q: np.ndarray) -> np.ndarray:
        """Return M(q), shape (n, n), symmetric positive definite [kg m^2]."""
        raise NotImplementedError

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Return C(q, q'), shape (n, n), with M' = C + C^T (paper eq. 4) [kg m^2 / s]."""
        raise NotImplementedError

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Return G(q), shape (n,) [Nm]."""
        raise NotImplementedError


@dataclass(frozen=True)
class SingleJoint(RigidBodyModel):
    """The paper's joint (Table 1): a point load ``mass`` at ``length`` plus extra inertia.

    ``M = mass * length^2 + inertia_extra``, ``C = 0``,
    ``G(q) = mass * g * length * cos(q)`` (q = 0 horizontal).

    ``inertia_extra`` [kg m^2] holds the link's own inertia, and, for a model of the whole
    drive (sensorless torque from motor current), the reflected motor-side inertia.
    """

    mass: float = 1.5
    length: float = 0.25
    inertia_extra: float = 0.0
    gravity_on: bool = True
    n: int = 1

    def inertia(self, q: np.ndarray) -> np.ndarray:
        return np.array([[self.mass * self.length ** 2 + self.inertia_extra]])

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.zeros((1, 1))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        g = GRAVITY if self.gravity_on else 0.0
        return self.mass * g * self.length * np.cos(np.asarray(q, dtype=float))

    @property
    def link_inertia(self) -> float:
        """Scalar inertia about the joint axis [kg m^2]."""
        return self.mass * self.length ** 2 + self.inertia_extra


@dataclass(frozen=True)
class TwoLinkPlanar(RigidBodyModel):
    """Planar 2R arm in a vertical plane, point masses at the link ends (analytic M, C, G).

    With ``a = m1 l1^2 + m2 (l1^2 + l2^2)``, ``b = m2 l1 l2``, ``d = m2 l2^2``:

        M = [[a + 2 b cos q2, d + b cos q2], [d + b cos q2, d]]
        C = b sin q2 [[-q2', -(q1' + q2')], [q1', 0]]           (M' = C + C^T)
        G = g [(m1 + m2) l1 cos q1 + m2 l2 cos(q1 + q2), m2 l2 cos(q1 + q2)]
    """

    m1: float = 1.5
    m2: float = 1.0
    l1: float = 0.25
    l2: float = 0.2
    n: int = 2

    def _abd(self) -> tuple[float, float, float]:
        a = self.m1 * self.l1 ** 2 + self.m2 * (self.l1 ** 2 + self.l2 ** 2)
        b = self.m2 * self.l1 * self.l2
        d = self.m2 * self.l2 ** 2
        return a, b, d

    def inertia(self, q: np.ndarray) -> np.ndarray:
        a, b, d = self._abd()
        c2 = np.cos(q[1])
        return np.array([[a + 2.0 * b * c2, d + b * c2], [d + b * c2, d]])

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        _, b, _ = self._abd()
        h = b * np.sin(q[1])
        return h * np.array([[-qd[1], -(qd[0] + qd[1])], [qd[0], 0.0]])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        c1 = np.cos(q[0])
        c12 = np.cos(q[0] + q[1])
        return GRAVITY * np.array([
            (self.m1 + self.m2) * self.l1 * c1 + self.m2 * self.l2 * c12,
            self.m2 * self.l2 * c12,
        ])


def stiffness_to_joint(k_linear: float, length: float) -> float:
    """Convert a contact stiffness at the link end [N/m] to joint stiffness [Nm/rad]: k L^2."""
    return float(k_linear) * float(length) ** 2
