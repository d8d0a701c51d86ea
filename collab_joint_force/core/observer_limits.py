"""Limits the observer's settings must respect: the bias re-zero's rate and the sensor's
resolution (pure functions; the observer node refuses settings outside them).

**Bias re-zero.** With ``bias_time_constant`` ``T_b`` the reported estimate is the raw one
high-passed while no contact is flagged or pending, ``b' = (r_raw - b) / T_b``. A contact whose
torque builds up as a ramp ``s t`` (the slowest rate the detector must see, ``s`` [Nm/s]) is
partly absorbed before it reaches the threshold ``F_t``: below the threshold
``r = s T_b (1 - exp(-t / T_b))``, so it crosses ``F_t`` at

    t_1 = -T_b ln(1 - F_t / (s T_b))          (never when s T_b <= F_t)

instead of ``t_0 = F_t / s``. The re-zero may delay the detection by at most ``max_delay``:
``t_1 - t_0 <= max_delay``; ``t_1`` decreases with ``T_b`` (to ``t_0`` as ``T_b -> inf``), so
the smallest accepted ``T_b`` is found by bisection (:func:`bias_time_constant_min`).
The observer's own ramp lag (``Kb s`` for the second order) and ``min_duration`` come on top
and are not the bias's doing.

**Sensor resolution.** A torque reading that moves in steps of ``res`` [Nm] (one encoder count
across the transmission stiffness, a current LSB times the torque constant) carries up to
``res / 2`` of quantization error, which in free motion the observer reports as external
torque. A ``collision_threshold`` below :data:`RESOLUTION_MULTIPLE` ``x res`` (so the error
stays within a quarter of the threshold) is refused (:func:`resolution_reasons`).
"""

from __future__ import annotations

import math
from typing import List

RESOLUTION_MULTIPLE = 2.0


def bias_delay(tb: float, threshold: float, rate: float) -> float:
    """Extra time [s] a ramp of ``rate`` [Nm/s] needs to reach ``threshold`` [Nm] through the
    bias re-zero of time constant ``tb`` [s] (``inf``: never; ``tb = 0``: off, 0)."""
    if tb <= 0.0:
        return 0.0
    x = threshold / (rate * tb)
    if x >= 1.0:
        return math.inf
    return -tb * math.log1p(-x) - threshold / rate


def bias_time_constant_min(threshold: float, rate: float, max_delay: float) -> float:
    """Smallest ``T_b`` [s] whose :func:`bias_delay` is at most ``max_delay`` [s]."""
    lo, hi = threshold / rate, threshold / rate
    while bias_delay(hi, threshold, rate) > max_delay:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if bias_delay(mid, threshold, rate) <= max_delay else (mid, hi)
    return hi


def bias_reasons(tb: float, threshold: float, rate: float, max_delay: float) -> List[str]:
    """Why ``bias_time_constant`` ``tb`` would hide a contact (empty when it does not)."""
    if tb <= 0.0 or not (threshold > 0.0 and rate > 0.0 and max_delay > 0.0):
        return []
    delay = bias_delay(tb, threshold, rate)
    if delay <= max_delay:
        return []
    tmin = bias_time_constant_min(threshold, rate, max_delay)
    what = 'never flag it' if math.isinf(delay) else f'delay its detection by {delay:.3g} s'
    return [f'bias_time_constant {tb:g} s would absorb a contact building up at '
            f'{rate:g} Nm/s (bias_contact_rate) and {what}, beyond bias_max_delay '
            f'{max_delay:g} s at collision_threshold {threshold:g} Nm: use >= {tmin:.3g} s '
            '(or 0 = off)']


def proposed_threshold(resolution: float) -> float:
    """The smallest ``collision_threshold`` [Nm] the resolution check accepts."""
    return RESOLUTION_MULTIPLE * resolution


def resolution_reasons(threshold: float, resolution: float) -> List[str]:
    """Why ``threshold`` [Nm] is too fine for a sensor of ``resolution`` [Nm] (0 = unknown)."""
    if resolution <= 0.0 or threshold >= proposed_threshold(resolution) * (1.0 - 1e-9):
        return []
    return [f'collision_threshold {threshold:g} Nm is below {RESOLUTION_MULTIPLE:g} x the '
            f'torque resolution {resolution:.4g} Nm (torque_resolution): quantization alone '
            f'would flag contacts; use >= {proposed_threshold(resolution):.4g} Nm']
