"""Exact discretization of the momentum observers and the gain region they accept.

See :mod:`collab_joint_force.core.observer.momentum` for the equations; this module holds the
closed-form
transition matrices (per joint, vectorized) and :func:`check_gains`.
"""

from __future__ import annotations

import math

import numpy as np

from collab_joint_force.core.arrays import ArrayLike

WN_DT_MAX = 1.0        # accuracy limit on wn * dt_nominal (second order)
K1_DT_MAX = 1.0        # accuracy limit on K1 * dt_nominal (first order)
ZETA_MIN = 0.5         # below: > 16 % overshoot, the paper claims none
ZETA_MAX = 20.0        # above: slow pole ~ wn / (2 zeta), the estimate crawls
_SERIES_W = 1e-3       # |delta dt^2| below which the expm uses its Taylor series
#: transitions :meth:`MomentumObserver.transition` keeps, one per dt (oldest dropped first)
CACHE_SIZE = 16


def per_joint(x: ArrayLike, n: int) -> np.ndarray:
    """``x`` (a scalar or n values) as a fresh (n,) float array."""
    return np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()


def format_values(x: ArrayLike) -> str:
    """``x`` for a message: one number when all values are equal, else the array."""
    a = np.atleast_1d(np.asarray(x, dtype=float))
    return f'{a[0]:g}' if a.size == 1 or np.all(a == a[0]) else np.array2string(a)


def check_gains(Ka: ArrayLike, Kb: ArrayLike, K1: ArrayLike, order: int = 2,
                dt_nominal: float = 0.002) -> list[str]:
    """Reasons why the gains are outside the stated region (empty list when accepted).

    Region: all three finite and > 0; order 2: ``sqrt(Ka) * dt_nominal <= 1`` and
    ``0.5 <= Kb sqrt(Ka) / 2 <= 20``; order 1: ``K1 * dt_nominal <= 1``.
    """
    if order not in (1, 2):
        return [f'observer order must be 1 or 2, got {order!r}']
    dt = float(dt_nominal)
    if not (math.isfinite(dt) and dt > 0.0):
        return [f'dt_nominal must be finite and > 0 s, got {dt_nominal!r}']
    reasons = []
    for name, val in (('Ka', Ka), ('Kb', Kb), ('K1', K1)):
        a = np.asarray(val, dtype=float)
        if not np.all(np.isfinite(a)):
            reasons.append(f'{name} must be finite, got {format_values(a)}')
        elif np.any(a <= 0.0):
            reasons.append(f'{name} must be > 0, got {format_values(a)}')
    if reasons:
        return reasons
    if order == 1:
        k1 = np.asarray(K1, dtype=float)
        if np.any(k1 * dt > K1_DT_MAX):
            reasons.append(f'K1 * dt = {format_values(k1 * dt)} exceeds the accuracy limit '
                           f'{K1_DT_MAX:g} (K1 <= {K1_DT_MAX / dt:g} 1/s at dt {dt:g} s)')
        return reasons
    ka = np.asarray(Ka, dtype=float)
    wn = np.sqrt(ka)
    if np.any(wn * dt > WN_DT_MAX):
        reasons.append(f'wn * dt = sqrt(Ka) * dt = {format_values(wn * dt)} exceeds the '
                       f'accuracy limit {WN_DT_MAX:g} (Ka <= {(WN_DT_MAX / dt) ** 2:g} at dt '
                       f'{dt:g} s)')
    zeta = np.asarray(Kb, dtype=float) * wn / 2.0
    if np.any(zeta < ZETA_MIN) or np.any(zeta > ZETA_MAX):
        reasons.append(f'damping zeta = Kb sqrt(Ka) / 2 = {format_values(zeta)} is outside '
                       f'[{ZETA_MIN:g}, {ZETA_MAX:g}] (Kb in [{format_values(2 * ZETA_MIN / wn)}, '
                       f'{format_values(2 * ZETA_MAX / wn)}] s for Ka = {format_values(ka)})')
    return reasons


def second_order_transition(Ka: np.ndarray, Kb: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """Closed-form ``expm(A dt)``, ``A = [[0, -1], [Ka, -Ka Kb]]``, per joint (vectorized).

    With ``a = Ka Kb / 2``, ``N = A + a I`` satisfies ``N^2 = delta I``, ``delta = a^2 - Ka``,
    so ``expm(A t) = e^{-a t} [cosh(sqrt(delta) t) I + sinh(sqrt(delta) t) / sqrt(delta) N]``
    (cos / sin for delta < 0, Taylor series near delta t^2 = 0). For delta > 0 the two
    exponentials are formed from the poles ``-Ka / (a + sqrt(delta))`` and
    ``-(a + sqrt(delta))`` directly, so nothing overflows for stiff gains or long dt.
    Returns ``(phi11, phi12, phi21, phi22)``, each shaped like ``Ka``.
    """
    Ka = np.asarray(Ka, dtype=float)
    a = 0.5 * Ka * np.asarray(Kb, dtype=float)
    delta = a * a - Ka
    w = delta * dt * dt
    ser = np.abs(w) < _SERIES_W
    pos = w >= _SERIES_W
    neg = w <= -_SERIES_W
    ec = np.empty_like(w)
    es = np.empty_like(w)   # e^{-a t} sinh(sqrt(delta) t) / (sqrt(delta) t)
    if ser.any():
        ws, dec = w[ser], np.exp(-a[ser] * dt)
        ec[ser] = dec * (1.0 + ws * (1.0 / 2 + ws * (1.0 / 24 + ws / 720)))
        es[ser] = dec * (1.0 + ws * (1.0 / 6 + ws * (1.0 / 120 + ws / 5040)))
    if neg.any():
        sq, dec = np.sqrt(-w[neg]), np.exp(-a[neg] * dt)
        ec[neg] = dec * np.cos(sq)
        es[neg] = dec * np.sin(sq) / sq
    if pos.any():
        ap, root = a[pos], np.sqrt(delta[pos])
        e_slow = np.exp(-dt * Ka[pos] / (ap + root))
        e_fast = np.exp(-dt * (ap + root))
        ec[pos] = 0.5 * (e_slow + e_fast)
        es[pos] = 0.5 * (e_slow - e_fast) / (root * dt)
    es = es * dt
    return ec + es * a, -es, es * Ka, ec - es * a


def second_order_transition_scalar(Ka: float, Kb: float, dt: float) -> tuple[float, ...]:
    """Scalar twin of :func:`second_order_transition` (same formulas, ``math`` only)."""
    a = 0.5 * Ka * Kb
    delta = a * a - Ka
    w = delta * dt * dt
    if abs(w) < _SERIES_W:
        dec = math.exp(-a * dt)
        ec = dec * (1.0 + w * (1.0 / 2 + w * (1.0 / 24 + w / 720)))
        es = dec * (1.0 + w * (1.0 / 6 + w * (1.0 / 120 + w / 5040))) * dt
    elif w < 0.0:
        sq, dec = math.sqrt(-w), math.exp(-a * dt)
        ec, es = dec * math.cos(sq), dec * math.sin(sq) / sq * dt
    else:
        root = math.sqrt(delta)
        e_slow, e_fast = math.exp(-dt * Ka / (a + root)), math.exp(-dt * (a + root))
        ec, es = 0.5 * (e_slow + e_fast), 0.5 * (e_slow - e_fast) / root
    return ec + es * a, -es, es * Ka, ec - es * a
