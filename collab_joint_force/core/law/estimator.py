"""Helpers of the impedance force controller: a second-order lag and a stiffness estimator.

Pure numpy, vectorized over arrays of any shape, dt explicit.
"""

from __future__ import annotations

import math

import numpy as np


class Lag2:
    """Second-order low-pass ``y'' = wn^2 (u - y) - 2 zeta wn y'`` (semi-implicit Euler).

    ``wn`` may be an array broadcastable to the signal shape (one bandwidth per row).  The
    controller uses it as the model of the force observer's lag (``obs_wn``), so that the
    desired force and the positions fed to the stiffness estimator are delayed like the
    observer's estimate ``tau_ext_hat`` is, and as a filtered differentiator (``yd``).
    """

    def __init__(self, shape: tuple[int, ...], wn: np.ndarray | float, zeta: float) -> None:
        self.set_params(wn, zeta)
        self.y = np.zeros(shape)
        self.yd = np.zeros(shape)

    def set_params(self, wn: np.ndarray | float, zeta: float) -> None:
        self.wn = np.asarray(wn, dtype=float)
        self.zeta = float(zeta)
        self._wn2 = self.wn * self.wn
        self._c1 = 2.0 * self.zeta * self.wn

    #: longest integration step [s]. Semi-implicit Euler on this oscillator diverges once
    #: wn dt passes ~0.8 (18 ms at the observer's 44.7 rad/s, 5 ms on the 4 wn row), and the
    #: law accepts periods up to dt_max = 20 ms when cycles are missed: longer periods are
    #: sub-stepped (the nominal 1 and 2 ms periods are one step, unchanged).
    H_MAX = 0.0025

    def update(self, u: np.ndarray, dt: float) -> np.ndarray:
        n = 1 if dt <= self.H_MAX else int(math.ceil(dt / self.H_MAX))
        h = dt / n
        for _ in range(n):
            self.yd += (self._wn2 * (u - self.y) - self._c1 * self.yd) * h
            self.y += self.yd * h
        return self.y


class StiffnessEstimator:
    """Environment stiffness from increments: a weighted mean of their ratios, with forgetting.

    Over a window of at most ``window`` seconds the force and the (lag-matched) position move
    by ``dF`` and ``dx``; when both are significant (``|dF| >= df_min``, ``|dx| >= dx_min``)
    and of the same sign (a spring), that increment is one sample of ``dF = k dx`` (the
    unknown surface position cancels) and

        w = min(dF^2, (k dx)^2),   num <- lam num + w dF/dx,   den <- lam den + w,
        k = num / den

    i.e. a weighted mean of the increments' ratios with forgetting ``lam`` per informative
    increment (no forgetting without excitation, so the estimate neither drifts nor winds up
    at steady state).  Each increment weighs by its weaker side: least squares weighs by
    ``dx^2`` (``dF dx / dx^2``) or, the reverse regression, by ``dF^2``, and each of them is
    dominated by one kind of bad increment.  A moving surface adds its own displacement to
    ``dx`` (``dF = k (dx - dx_s)``): a long motion following it with a small force change
    reads far too soft, and weighed by ``dx^2`` it dominated: in the 30-minute soak an 8000
    N/m surface moving 4 mrad at 0.2 Hz read 400-800 N/m and the contact bounced.  Force
    noise on a short motion reads too stiff, and weighed by ``dF^2`` it slowed the tracking of
    a sine ``Fd`` (paper 4.2: RMS 0.034 -> 0.043 Nm).  With the weaker side both count little.
    The anchor is re-taken after each decided increment (used, or rejected for the wrong
    sign), after a force change ``|dF| >= df_break`` without motion or against it (a stiffness
    change or a moving surface, not information on ``k``; flagged in ``brk``), after
    ``window`` seconds and while inactive.  ``k`` is
    bounded to ``[k_lo, k_hi]``.  All arrays have the shape given at construction.
    """

    def __init__(self, shape: tuple[int, ...], k0: float, k_lo: float, k_hi: float,
                 forget: float, df_min: float, dx_min: float, window: float,
                 df_break: float = 0.15) -> None:
        self.shape = shape
        self.k_lo, self.k_hi = float(k_lo), float(k_hi)
        self.forget, self.df_min, self.dx_min = float(forget), float(df_min), float(dx_min)
        self.df_break = float(df_break)
        self.window = float(window)
        self.reset(k0)

    def reset(self, k0: float | np.ndarray) -> None:
        self.k = np.broadcast_to(np.asarray(k0, dtype=float), self.shape).copy()
        self.num = np.zeros(self.shape)
        self.den = np.zeros(self.shape)
        self.xa = np.zeros(self.shape)
        self.fa = np.zeros(self.shape)
        self.age = np.zeros(self.shape)
        self.armed = np.zeros(self.shape, dtype=bool)
        self.unarmed = ~self.armed
        self.brk = None
        self.samples = np.zeros(self.shape, dtype=np.int64)

    def restart(self, mask: np.ndarray, k: np.ndarray) -> None:
        """Forget the data of the entries in ``mask`` (bool, broadcastable), keep ``k`` there."""
        self.k = np.where(mask, k, self.k)
        self.num = np.where(mask, 0.0, self.num)
        self.den = np.where(mask, 0.0, self.den)
        self.unarmed = self.unarmed | mask

    def update(self, x: np.ndarray, f: np.ndarray, active: np.ndarray, dt: float,
               learn: np.ndarray | bool = True) -> np.ndarray:
        """Feed lag-matched position ``x`` and force ``f``; returns ``k``.

        ``active``: entries in contact (anchors follow the signals elsewhere); ``learn``:
        entries whose increments may change ``k``.  ``self.brk`` flags the entries where a
        force change without motion (a model change) was seen in this update.
        """
        dx = x - self.xa
        df = f - self.fa
        big_f = np.abs(df) >= self.df_min
        big_f &= self.armed
        rearm = self.age > self.window
        rearm |= self.unarmed
        if np.count_nonzero(big_f):
            moved = np.abs(dx) >= self.dx_min
            decided = big_f & moved
            spring = df * dx > 0.0
            ev = decided & spring & learn
            if np.count_nonzero(ev):
                lam = self.forget
                # an increment weighs by its weaker side, the force or k dx (both in Nm)
                w = np.minimum(df * df, (self.k * dx) ** 2)
                r = df / np.where(ev, dx, 1.0)
                self.num = np.where(ev, lam * self.num + w * r, self.num)
                self.den = np.where(ev, lam * self.den + w, self.den)
                k = self.num / np.where(ev, self.den, 1.0)
                self.k = np.where(ev, np.minimum(np.maximum(k, self.k_lo), self.k_hi), self.k)
                self.samples = self.samples + ev
            brk = big_f & (np.abs(df) >= self.df_break) & ~(moved & spring)
            rearm = rearm | decided | brk
            self.brk = brk
        else:
            self.brk = None
        self.age += dt
        if np.count_nonzero(rearm):
            self.xa = np.where(rearm, x, self.xa)
            self.fa = np.where(rearm, f, self.fa)
            self.age = np.where(rearm, 0.0, self.age)
        self.armed = active
        self.unarmed = ~active
        return self.k


class OscillationDetector:
    """A self-sustained oscillation of the force error: a Schmitt trigger counting half-cycles.

    The force error going from above ``+band`` to below ``-band`` (or back) is one half-cycle;
    ``count`` half-cycles in a row, each within ``half_max`` seconds of the previous one (an
    oscillation faster than ``1 / (2 half_max)`` Hz), fire.  The controller's contact loop is
    an integrator whose only instability is an underestimated stiffness (``rho = k / k_hat``
    large, module docstring of ``impedance``): an oscillation there means ``k_hat`` is low.
    Step responses (one overshoot), a sine ``Fd`` and a moving surface (below 1 Hz) do not
    fire, nor does a force error held at zero (free motion).  Arrays have the shape given at
    construction.
    """

    def __init__(self, shape: tuple[int, ...], band: float, half_max: float,
                 count: int) -> None:
        self.set_params(band, half_max, count)
        self.side = np.zeros(shape, dtype=np.int8)
        self.timer = np.zeros(shape)
        self.n = np.zeros(shape, dtype=np.int64)

    def set_params(self, band: float, half_max: float, count: int) -> None:
        self.band, self.half_max, self.count = float(band), float(half_max), int(count)

    def update(self, ef: np.ndarray, dt: float) -> np.ndarray | None:
        """Feed the force error; returns a bool array of the entries that fired, or None."""
        self.timer += dt
        # the common cases cost two comparisons: inside the band, or beyond it on the side
        # already seen (sign: +1 above the band, -1 below, 0 inside)
        sign = (ef > self.band).view(np.int8) - (ef < -self.band).view(np.int8)
        if not np.count_nonzero(sign - self.side * (sign != 0)):
            return None
        side = self.side
        flip = sign * side < 0
        fresh = (sign != 0) & (side == 0)
        self.side = np.where(sign != 0, sign, side).astype(np.int8)
        if not np.count_nonzero(flip):
            self.timer = np.where(fresh, 0.0, self.timer)
            return None
        # a half-cycle slower than half_max starts the count over
        self.n = np.where(flip, np.where(self.timer <= self.half_max, self.n + 1, 1), self.n)
        self.timer = np.where(flip | fresh, 0.0, self.timer)
        fired = self.n >= self.count
        if not np.count_nonzero(fired):
            return None
        self.n = np.where(fired, 0, self.n)
        return fired
