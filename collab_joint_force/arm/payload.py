"""An end-effector payload identified from the observer's residual in free motion (issue 26,
item 1: the single joint's ``~/identify`` extended to the arm).

A payload the model is not told about (a tool, a held part: mass ``m`` at ``c`` in the last
link's frame) is, to the observer, external torque: in free motion ``r = -Delta tau``, the
torque the model misses. Slowly moving, that is its weight's: with pinocchio's joint-torque
regressor taken at rest, ``G(q) = Y_g(q) pi``, linear in each body's dynamic parameters
``pi = (m, m c, I)``; the payload adds ``delta = (m, m c_x, m c_y, m c_z)`` to the last body's
first four, so

    r_k = -Y_last(q_k) delta          (Y_last: the last body's four columns of Y_g, n x 4)

and the least squares over the samples of a free motion, ``delta = -(sum Y^T Y)^-1 sum Y^T r``,
gives the mass and the centre of mass (``c = delta[1:] / delta[0]``). The four are observable
once the last link has been turned through different orientations (a posture change moves the
lever ``m c`` across the gravity axis); :meth:`PayloadFit.solve` refuses a fit whose normal
matrix is ill-conditioned, naming the motion that is missing. The dynamic part (``m`` times the
flange's acceleration) is left in the residual: at 0.5 rad/s and 1 rad/s^2 it is about 3 % of
the weight's torque. :meth:`~collab_joint_force.arm.urdf.UrdfModel.with_payload` gives the
observer the identified model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .urdf import UrdfModel

#: the normal matrix's condition number above which the fit is refused
COND_MAX = 1e6
#: after the observer starts, its estimate is left this long [s] out of a fit (its step
#: response at Ka = 2000 has settled to under 1 % by then)
SETTLE = 0.3


@dataclass(frozen=True)
class Payload:
    """An identified payload: ``mass`` [kg], ``com`` [m] in the last joint's frame, the fit's
    ``rms`` residual [Nm] and the ``samples`` it used."""

    mass: float
    com: tuple
    rms: float
    samples: int


class PayloadFit:
    """Accumulates free-motion samples ``(q, r)`` of ``model`` (module docstring)."""

    def __init__(self, model: UrdfModel) -> None:
        self.model = model
        self._a = np.zeros((4, 4))
        self._b = np.zeros(4)
        self._rr = 0.0
        self.samples = 0

    def regressor(self, q: np.ndarray) -> np.ndarray:
        """``Y_last(q)`` (n x 4): the last body's mass and first-moment columns at rest."""
        m = self.model
        pin = m._pin
        zero = np.zeros(m.model.nv)
        y = np.array(pin.computeJointTorqueRegressor(m.model, m.data, m._config(q), zero, zero))
        last = m.model.njoints - 1
        cols = slice(10 * (last - 1), 10 * (last - 1) + 4)
        return y[m._idx, cols]

    def add(self, q: np.ndarray, r: np.ndarray) -> None:
        """One sample: the joint angles and the observer's estimate, in free motion."""
        y = self.regressor(q)
        r = np.asarray(r, dtype=float)
        self._a += y.T @ y
        self._b -= y.T @ r
        self._rr += float(r @ r)
        self.samples += 1

    def solve(self) -> Optional[Payload]:
        """The payload, or None when the motion has not made all four observable (the
        normal matrix's condition number above ``COND_MAX``)."""
        if self.samples < 4 or np.linalg.cond(self._a) > COND_MAX:
            return None
        delta = np.linalg.solve(self._a, self._b)
        # residual sum of squares of r + Y delta, from the accumulated sums
        rss = self._rr + 2.0 * float(delta @ (-self._b)) + float(delta @ self._a @ delta)
        rms = float(np.sqrt(max(rss, 0.0) / (self.samples * self.model.n)))
        mass = float(delta[0])
        com = tuple((delta[1:] / mass).tolist()) if abs(mass) > 1e-6 else (0.0, 0.0, 0.0)
        return Payload(mass, com, rms, self.samples)


class PayloadWindow:
    """The samples of the last ``window`` [s of stamps] for ``~/identify`` on an arm (the
    observer node, ``model: urdf``): every ``every``-th estimate with its joint angles. An
    unannounced payload holds the contact flag up (its weight is external torque to the
    model), so the flag cannot tell free motion here: the caller asks in free motion, and the
    fit's residual (:attr:`Payload.rms`) shows a window that was not (a push, a contact).
    :meth:`fit` solves :class:`PayloadFit` over them; what it finds is the payload the
    *current* model misses, so it is added to the payload the model already carries
    (``mass``, ``com``):

        m' = m + dm,    c' = (m c + d(mc)) / m'
    """

    def __init__(self, model: UrdfModel, window: float, every: int = 5,
                 settle: float = SETTLE) -> None:
        from collections import deque
        self.model, self.window, self.every = model, float(window), max(int(every), 1)
        self.settle = float(settle)
        self._samples: 'deque[tuple]' = deque()
        self._count = 0
        self._from = -np.inf

    def restart(self, t: float) -> None:
        """The observer (re)started at stamp ``t`` [s]: its estimate converges over the next
        ``settle`` seconds (its step response), which no fit may take for a payload."""
        self.clear()
        self._from = t + self.settle

    def add(self, t: float, q: np.ndarray, r: np.ndarray) -> None:
        """One estimate (stamp ``t`` [s])."""
        self._count += 1
        if self._count % self.every or t < self._from:
            return
        s = self._samples
        s.append((t, np.array(q, dtype=float), np.array(r, dtype=float)))
        while s and s[0][0] < t - self.window:
            s.popleft()

    def clear(self) -> None:
        """Forget the samples (the model changed: they were taken against the old one)."""
        self._samples.clear()

    @property
    def span(self) -> float:
        """The stamps' span of the kept samples [s]."""
        return self._samples[-1][0] - self._samples[0][0] if len(self._samples) > 1 else 0.0

    def fit(self, mass: float, com: tuple) -> tuple:
        """``(Payload or None, reason)``: the total payload (the current ``mass`` [kg] at
        ``com`` [m] plus what the samples show the model missing), or None and why."""
        fit = PayloadFit(self.model)
        for _t, q, r in self._samples:
            fit.add(q, r)
        found = fit.solve()
        if found is None:
            return None, (f'{fit.samples} free-motion samples over {self.span:.1f} s do not '
                          'make the payload observable: turn the last links through several '
                          'postures (the wrist across gravity)')
        dm = found.mass
        first = mass * np.asarray(com, dtype=float) + dm * np.asarray(found.com, dtype=float)
        total = mass + dm
        if total <= 0.0:
            return None, f'identified a payload of {total:.3f} kg (negative): not applied'
        return Payload(total, tuple((first / total).tolist()), found.rms, found.samples), ''
