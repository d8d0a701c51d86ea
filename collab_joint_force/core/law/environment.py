"""An explicit estimate of the surface per joint: where it is, how it moves, how stiff it is.

Issue 23.  Coordinates ``x = s q`` (``s`` the side: the surface lies toward ``+x``), joint
angles [rad]; the contact is a spring on the penetration,

    F = k (x - x_e)        (x > x_e; k = k_lin L^2 [Nm/rad], k_lin [N/m at the link end])

with ``x`` the link angle and ``F`` the contact force.  The surface ``x_e`` moves, ``k``
changes slowly.  Both are estimated jointly by an extended Kalman filter (EKF) over

    z = [x_e, x_e', x_e'', theta],   theta = ln k

* motion model (constant acceleration driven by white jerk ``j``, spectral density
  ``q_jerk`` [(rad/s^3)^2 s]; the acceleration decays with rate ``alpha`` so that a
  prediction without measurements stays bounded; ``theta`` a random walk of density
  ``q_logk`` [1/s]):

      x_e(k+1)   = x_e + T x_e' + T^2/2 x_e''
      x_e'(k+1)  = x_e' + T x_e''
      x_e''(k+1) = exp(-alpha T) x_e'' + w_a,      theta(k+1) = theta + w_theta
      Q = q_jerk [[T^5/20, T^4/8, T^3/6], [T^4/8, T^3/3, T^2/2], [T^3/6, T^2/2, T]]
          (+) q_logk T

* measurement (scalar, the force of a time-aligned pair ``(x_m, F_m)``, noise std ``r``):

      F_m = exp(theta) (x_m - x_e) + v,   H = [-k, 0, 0, F_bar]
      S = H P H^T + r^2,  K = P H^T / S,  z += K (F_m - h(z)),
      P = P - K S K^T   (symmetrized)

  only while the force is firmly positive (``F_m > f_gate``): below it the spring law gives
  an inequality, ``x_e >= x_m``, applied as a clamp.  ``dh/dtheta = h`` is taken as
  ``F_bar``, the measured force's mean over ``f_tau`` = 50 ms, not as the predicted or the
  measured force of the sample: either one correlates with the innovation (the motion
  model's tracking error ``eps`` enters ``h = k (pen + eps)`` and ``nu = -k eps``, so
  ``E[H_theta nu] = -k^2 E[eps^2]``; the measured force carries the noise, ``+r^2``), and
  ``ln k``, weakly observable while the joint follows the surface, drifts: measured on a
  10000 N/m surface moving 1 deg at 0.5 Hz under a constant force, 10000 -> 772 N/m in 6 s
  on the predicted force, -> 1e6 (the bound) on the measured one, 8400-12200 on ``F_bar``
  (test/test_law_environment.py).

Why the log stiffness: the sweep spans 1000-100000 N/m, and the loop's stability depends on
the *ratio* ``rho = k / k_hat`` (module docstring of :mod:`.controller`), so a standard
deviation of ``theta`` is the relative error the command's gate needs (``k_std = k std(theta)``
is published).  Why an EKF rather than the increments' RLS it replaces
(:class:`~.estimator.StiffnessEstimator`): ``dF = k (dx - dx_e)`` has two unknowns per
increment, and the RLS, which has no surface motion in its model, attributes ``dx_e`` to ``k``;
the increments of a surface already moving at the first contact read 5.8x stiff (issue 23,
10000 N/m moving 0.3 deg at 0.3 Hz from t = 0: 58000 N/m).  In the EKF the surface's motion
is a state with a smooth prior and the stiffness a nearly constant one: the innovation that a
smooth motion explains goes to the motion, the one that comes with the joint's own motion
relative to the surface (the onset, an Fd change) to ``k``; no dead bands, timers or windows.
Where neither is excited (the joint following the surface under a constant force) ``k`` is
not observable, its variance grows by ``q_logk``, and nothing needs it to be: the command
(:mod:`.surface`) is exact at DC for any ``k_hat`` (``x_e`` absorbs the error).

The time-aligned pair.  The observer's estimate lags the external torque by its second-order
model ``H`` (``obs_wn``, ``obs_zeta``: 45 ms at Ka = 2000); the dual-encoder joint torque
``tau_j`` (``joint_states.effort``) is latched with the link angle, and at the link
``tau_ext = D - tau_j`` with ``D = M q'' + G(q) + tau_f(q')`` slow in contact.  Hence the
complementary estimate (:func:`fast_force`), which keeps the observer's low frequencies
(gravity, friction, the bias) and takes the fast part from the joint torque:

    tau_fast = tau_hat - (tau_j - H tau_j) = tau_ext - (1 - H) D

paired with the link angle of the same stamp (delay 0).  Without a joint torque the pair is
the observer's force and the link angle through the same ``H`` (delay ``2 zeta / wn``); the
prediction (:meth:`SurfaceEKF.predicted`) is taken over that delay plus the servo's.
What separates the joint's motion from the surface's (the soft-surface failure of the first
version: 2000 N/m read 11-27x stiff with a claimed 10-25 % std).  The joint's angle is
measured, so ``F = k (x - x_e)`` pins ``x_e`` once ``k`` is known; what leaves the two
ambiguous is that a joint moving at ``x'`` with the force rising at ``F'`` fits every pair
``k (x' - x_e') = F'``: the onset, where the joint moves against a still surface, is read as
a stiff surface moving with the joint as easily as a softer still one, unless the motion model
makes a surface moving with the joint the unlikelier reading.  Measured (sweep cells replayed
through the filter on their recorded pairs; ``k_hat / k`` one second after the contact):

* the surface's motion prior.  ``q_jerk`` = 1 lets the surface reach 0.09 rad/s within the
  0.3 s of a soft onset, nine times the approach: the onset taught ``k`` nothing and it
  stayed at the ``Kv`` prior (5x on 2000 N/m).  ``q_jerk`` = 0.01 (the sweep's fastest motion,
  0.3 deg at 1 Hz, has a jerk amplitude of 1.3 rad/s^3: its 3rd-order tracker still has a
  bandwidth of 2.2 Hz on 2000 N/m, 8 Hz on 100000) and a surface at rest when touched
  (``std_v`` 0.003 rad/s, ``std_a`` 0.02 rad/s^2 at the start: the approach is 0.01) move the
  onset's information to ``k``;
* the measurement noise.  The pair's error is 0.014-0.026 Nm rms but coloured: ``(1 - H)`` of
  the link's friction and inertia, correlated over 20-40 ms (autocorrelation 0.6-0.7 at
  10 samples on 2000 N/m, where the joint dithers), so a white ``r`` of its rms made the filter
  take 20 correlated samples for 20 independent ones; its ``ln k`` std collapsed from 1 to 0.18
  in the first 12 ms of an onset on 10000 N/m, locked at 1.7x.  ``r`` = 0.1 Nm (the rms
  times the square root of the correlation length) is the white noise with the same
  information; it also slows the drift of ``ln k`` along the unobservable direction (a still
  joint pressing a still surface under white noise: 7x in 5 s at ``r`` = the noise's std,
  1.4x at 5x it).  Its std falls as slowly as the information comes, so the command's gate
  (``env_k_gate``) is 0.5, not 0.3: at 0.3 the command took over too late on the surface
  moving from t = 0 (10000 N/m, Fd 1.5: one contact loss, 1.08 Nm; 0.074 Nm at 0.5);
* the start.  The estimate starts when the pair's force is firm (:data:`.surface.START_GATE`),
  not at the observer's contact flag, which on 100000 N/m comes 26 ms and 0.94 Nm into the
  contact, after the onset's ramp.

``k_hat / k`` (median from one second into the contact) before -> after, on the sweep's
cells with ``env_command`` off: 2000 N/m still, Fd 0.5: 11.1 -> 2.0; moving 0.5 deg at
0.2 Hz, Fd 0.5: 17.1 -> 1.95; 10000 N/m still, Fd 2.9: 2.0 -> 1.006; 100000 N/m still,
Fd 2.9: 0.18 -> 0.53.  Over 72 cells (the soft moving ones, the still ones, stiff moving,
the moving-from-t=0, ramp and stiffness-step rows) the worst ``|k_hat / k - 1|`` of a stable
cell went from a median 6.95 to 0.44 (21 of 53 within 30 %, none before) and the surface
position error from a median 1.80 to 0.61 mm (24 of 53 within 0.5 mm, 10 before).  What the pair
cannot tell apart stays ambiguous: a stiffness ramp under a constant force (the law pulls the
joint back as fast as the surface stiffens, ``F`` does not change: a surface receding with
the joint fits as well) and the soft onset's remaining 2x (the prior's 5x, half undone).

The command from this estimate (:mod:`.surface`, ``env_command``) on the same 72 cells, off ->
on: stable 53 -> 65, within the baseline where it is stable 28 -> 30 of 34, at half its error
or better 36 -> 53, without a false collision 56 -> 68; 2000 N/m moving 16 -> 16 stable (4
with the first filter), 5000 N/m at 0.5-1 Hz 4 -> 10 (0).  It stays off by default: the
demo's single-joint scenarios (run offline, ``Kv`` wrong by 5x there) meet 85 of 106 targets
with it against 103 without (``moving_2deg_0.5hz`` two contact losses, ``paper_4_3``,
``surface_softening``, ``still_stiff_0.2``, ``stiffening_moving`` among them), and on 100000
N/m still under 0.5 Nm the onset hands over a ``k_hat`` 12x low (8600 N/m, its std(ln k)
already below ``env_k_gate``): the loop through the estimate (gain ``1 - rho``) loses the
contact and the predicted surface, receding with the joint, leads it 8 mrad away.

Pure numpy, vectorized over joints, ``dt`` explicit, no clock.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

__all__ = ['beyond', 'EnvironmentEstimate', 'SurfaceEKF', 'SurfaceSnapshot', 'fast_force']


class EnvironmentEstimate(NamedTuple):
    """The law's estimate of the surface per joint (arrays of shape ``(n,)``, NaN where no
    contact was ever made): ``qe``, ``qe_std`` its position [rad, joint angle], ``ve``,
    ``ve_std`` its velocity [rad/s], ``ae`` its acceleration [rad/s^2], ``k``, ``k_std`` its
    stiffness [N/m at the link end]; ``in_hand`` the joints whose estimate the command uses
    (recent and confident); ``beyond`` the joints whose surface moves beyond what the loop can
    follow (:func:`beyond`)."""

    qe: np.ndarray
    qe_std: np.ndarray
    ve: np.ndarray
    ve_std: np.ndarray
    ae: np.ndarray
    k: np.ndarray
    k_std: np.ndarray
    in_hand: np.ndarray
    beyond: np.ndarray


class SurfaceSnapshot:
    """One cycle's EKF state, read as an :class:`EnvironmentEstimate`: the same attributes
    (``qe``, ``qe_std``, ``ve``, ``ve_std``, ``ae``, ``k``, ``k_std``, ``in_hand``,
    ``beyond``), computed when read (a status is built every cycle; most are never read);
    :meth:`estimate` gives the tuple."""

    __slots__ = ('_z', '_P', '_k', 'in_hand', 'beyond', '_side', '_L2', '_nan')

    def __init__(self, z: np.ndarray, P: np.ndarray, k: np.ndarray, in_hand: np.ndarray,
                 side: np.ndarray, L2: float, seen: np.ndarray,
                 beyond: Any = None) -> None:
        self._z, self._P, self._k, self.in_hand = z, P, k, in_hand
        self.beyond = np.zeros(len(k), bool) if beyond is None else beyond
        self._side, self._L2 = side, L2
        self._nan = np.where(seen, 1.0, math.nan)

    def _sd(self, i: int) -> np.ndarray:
        return np.sqrt(np.maximum(self._P[:, i, i], 0.0)) * self._nan

    qe = property(lambda self: self._side * self._z[:, 0] * self._nan,
                  doc='surface position [rad, joint angle]')
    qe_std = property(lambda self: self._sd(0), doc='its std [rad]')
    ve = property(lambda self: self._side * self._z[:, 1] * self._nan,
                  doc='surface velocity [rad/s]')
    ve_std = property(lambda self: self._sd(1), doc='its std [rad/s]')
    ae = property(lambda self: self._side * self._z[:, 2] * self._nan,
                  doc='surface acceleration [rad/s^2]')
    k = property(lambda self: self._k / self._L2 * self._nan,
                 doc='stiffness [N/m at the link end]')
    k_std = property(lambda self: self.k * self._sd(3), doc='its std [N/m] (k std(ln k))')

    def estimate(self) -> EnvironmentEstimate:
        """The snapshot as the tuple."""
        return EnvironmentEstimate(*(getattr(self, f) for f in EnvironmentEstimate._fields))


def beyond(a: np.ndarray, a_std: np.ndarray, k: np.ndarray, tau: float, fd: np.ndarray,
           a_peak: np.ndarray, decay: float, limit: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The surface moves beyond what the loop can follow (issue 23, target 7): the error a
    predictor of the surface's position and velocity ``tau`` late leaves uncancelled,

        e = (1/2) a_max tau^2 k          [Nm; k in Nm/rad, a_max in rad/s^2]

    (the bound of :mod:`collab_joint_force.sweep.bound` on the estimated surface), reaches
    ``limit`` Fd (0.5: the bound's feasible class ends there).  ``a_max`` is the estimated
    acceleration's magnitude less one std (the credible part), held at its peak and decaying
    by the factor ``decay`` per cycle (a sine's acceleration passes zero twice a period).
    Returns ``(beyond, a_peak)``, ``a_peak`` the held value for the next cycle."""
    a_now = np.maximum(np.abs(a) - a_std, 0.0)
    a_peak = np.maximum(a_now, a_peak * decay)
    return 0.5 * a_peak * tau * tau * k >= limit * fd, a_peak


def fast_force(tau_hat: np.ndarray, tau_j: np.ndarray, tau_j_lagged: np.ndarray) -> np.ndarray:
    """The complementary external torque ``tau_hat - (tau_j - H tau_j)`` [Nm] (module
    docstring): the observer's estimate with its lag undone by the joint torque."""
    return tau_hat - (tau_j - tau_j_lagged)


class SurfaceEKF:
    """The EKF of the module docstring over ``n`` joints: ``z`` (n, 4), ``P`` (n, 4, 4).

    ``SurfaceEKF(n, q_jerk, q_logk, r, alpha, th_lo, th_hi)``; ``start(mask, x_e, theta,
    std)`` (a first contact: the prior), ``predict(dt)``, ``update(x_m, F_m, mask)``,
    ``clamp_free(x_m, mask)`` (no force: the surface lies beyond the link), ``predicted(tau)``
    (position and velocity ``tau`` ahead).  ``seen`` marks joints with an estimate, ``age``
    the time since their last measurement update [s].
    """

    def __init__(self, n: int, q_jerk: float, q_logk: float, r: float, alpha: float,
                 th_lo: float, th_hi: float) -> None:
        self.n = int(n)
        self.set_params(q_jerk, q_logk, r, alpha, th_lo, th_hi)
        self.z = np.zeros((self.n, 4))
        self.P = np.tile(np.eye(4), (self.n, 1, 1))
        self.seen = np.zeros(self.n, dtype=bool)
        self.age = np.full(self.n, math.inf)
        self._dt = -1.0
        self._dt_last = 0.0
        self.f_tau = 0.05
        self.f_bar = np.zeros(self.n)
        self.a_peak = np.zeros(self.n)     # the held acceleration of :func:`beyond`
        self.lost_for = np.zeros(self.n)   # a contact lost on a moving surface: time left [s]

    def set_params(self, q_jerk: float, q_logk: float, r: float, alpha: float,
                   th_lo: float, th_hi: float) -> None:
        self.q_jerk, self.q_logk, self.r2 = float(q_jerk), float(q_logk), float(r) ** 2
        self.alpha, self.th_lo, self.th_hi = float(alpha), float(th_lo), float(th_hi)
        self._dt = -1.0

    def _model(self, dt: float) -> None:
        if dt == self._dt:
            return
        self._dt = dt
        a = math.exp(-self.alpha * dt)
        self._F = np.array([[1.0, dt, 0.5 * dt * dt, 0.0], [0.0, 1.0, dt, 0.0],
                            [0.0, 0.0, a, 0.0], [0.0, 0.0, 0.0, 1.0]])
        Q = np.zeros((4, 4))
        Q[:3, :3] = self.q_jerk * np.array([
            [dt ** 5 / 20.0, dt ** 4 / 8.0, dt ** 3 / 6.0],
            [dt ** 4 / 8.0, dt ** 3 / 3.0, dt ** 2 / 2.0],
            [dt ** 3 / 6.0, dt ** 2 / 2.0, dt]])
        Q[3, 3] = self.q_logk * dt
        self._Q = Q

    def start(self, mask: np.ndarray, x_e: np.ndarray, theta: np.ndarray,
              std: tuple[Any, Any, Any, Any], f0: Any = 0.0) -> None:
        """Set the prior of the joints in ``mask``: mean ``[x_e, 0, 0, theta]``, independent
        standard deviations ``std`` (each a scalar or an (n,) array)."""
        m = np.asarray(mask, dtype=bool)
        z0 = np.zeros((self.n, 4))
        z0[:, 0], z0[:, 3] = x_e, np.clip(theta, self.th_lo, self.th_hi)
        P0 = np.zeros((self.n, 4, 4))
        for i, s in enumerate(std):
            P0[:, i, i] = np.broadcast_to(np.asarray(s, dtype=float), (self.n,)) ** 2
        self.z = np.where(m[:, None], z0, self.z)
        self.P = np.where(m[:, None, None], P0, self.P)
        self.seen = self.seen | m
        self.age = np.where(m, 0.0, self.age)
        self.f_bar = np.where(m, f0, self.f_bar)
        self.a_peak = np.where(m, 0.0, self.a_peak)

    def predict(self, dt: float) -> None:
        """The motion model over ``dt`` (every joint with an estimate)."""
        self._model(dt)
        self._dt_last = dt
        F = self._F
        self.z = self.z @ F.T
        self.P = F @ self.P @ F.T + self._Q
        self.age = self.age + dt

    def update(self, x_m: np.ndarray, f_m: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """One scalar measurement ``F_m`` at ``x_m`` on the joints of ``mask``; returns the
        normalized innovation ``(F_m - h) / sqrt(S)`` (0 elsewhere)."""
        m = np.asarray(mask, dtype=bool) & self.seen
        if not np.count_nonzero(m):
            return np.zeros(self.n)
        z, P = self.z, self.P
        k = np.exp(z[:, 3])
        pen = x_m - z[:, 0]
        # dh/dtheta = F, taken as the force's slow mean: evaluated on the predicted or the
        # measured force it correlates with the innovation (the motion model's tracking
        # error, the noise) and biases theta, down or up (module docstring)
        b = min(1.0, self._dt_last / self.f_tau) if self.f_tau > 0 else 1.0
        self.f_bar = np.where(m, self.f_bar + b * (np.maximum(f_m, 0.0) - self.f_bar),
                              self.f_bar)
        # H = [-k, 0, 0, F_bar]: P H^T and H P H^T from two columns of P
        fb = self.f_bar
        PH = P[:, :, 3] * fb[:, None] - P[:, :, 0] * k[:, None]
        S = PH[:, 3] * fb - PH[:, 0] * k + self.r2
        K = PH / S[:, None]
        nu = f_m - k * pen
        z_new = z + K * nu[:, None]
        # P - K S K^T (= (I - K H) P for a symmetric P)
        P_new = P - K[:, :, None] * PH[:, None, :]
        z_new[:, 3] = np.minimum(np.maximum(z_new[:, 3], self.th_lo), self.th_hi)
        if np.count_nonzero(m) == self.n:
            self.z, self.P = z_new, P_new
            self.age = np.zeros(self.n)
            return nu / np.sqrt(S)
        self.z = np.where(m[:, None], z_new, z)
        self.P = np.where(m[:, None, None], P_new, P)
        self.age = np.where(m, 0.0, self.age)
        return np.where(m, nu / np.sqrt(S), 0.0)

    def clamp_free(self, x_m: np.ndarray, mask: np.ndarray) -> None:
        """No force on the joints of ``mask``: the surface lies at or beyond ``x_m``
        (``x_e >= x_m``; its velocity is not changed)."""
        m = np.asarray(mask, dtype=bool) & self.seen
        if np.count_nonzero(m):
            self.z[:, 0] = np.where(m, np.maximum(self.z[:, 0], x_m), self.z[:, 0])

    def predicted(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """``(x_e, x_e')`` predicted ``tau`` [s] ahead by the motion model (no noise)."""
        z = self.z
        return (z[:, 0] + tau * z[:, 1] + 0.5 * tau * tau * z[:, 2], z[:, 1] + tau * z[:, 2])

    @property
    def k(self) -> np.ndarray:
        """The stiffness [Nm/rad]."""
        return np.exp(self.z[:, 3])

    def std(self) -> np.ndarray:
        """Standard deviations of the state, (n, 4)."""
        return np.sqrt(np.maximum(np.einsum('nii->ni', self.P), 0.0))
