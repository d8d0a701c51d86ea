"""Limits the observer's settings must respect: the bias re-zero's rate and the sensor's
resolution (pure functions; the observer node refuses settings outside them).

**Bias re-zero.** With ``bias_time_constant`` ``T_b`` the reported estimate is the raw one
high-passed while no contact is flagged or pending, ``b' = (r_raw - b) / T_b``. A contact whose
torque builds up as a ramp ``d = s t`` (``s`` [Nm/s] the slowest rate the detector must see)
is partly absorbed before the estimate reaches the threshold ``F_t``. For a bare ramp (no
observer lag) ``r = s T_b (1 - exp(-t / T_b))`` crosses ``F_t`` at
``t_1 = -T_b ln(1 - F_t / (s T_b))`` instead of ``t_0 = F_t / s``, never when
``s T_b <= F_t`` (:func:`bias_delay`, a lower bound). The observer's own low-pass makes the
raw estimate start slower still, so the check runs the observer itself
(:func:`detection_time`: the discrete second- or first-order observer of :mod:`.observer` at
the nominal period, fed the ramp, with and without the re-zero) and accepts ``T_b`` when the
re-zero delays the crossing by at most ``max_delay``; the smallest accepted ``T_b`` is found by
bisection (:func:`bias_time_constant_min`). ``min_duration`` comes on top either way.

**Sensor resolution.** A torque reading that moves in steps of ``res`` [Nm] (one encoder count
across the transmission stiffness, a current LSB times the torque constant) carries up to
``res / 2`` of quantization error, which in free motion the observer reports as external
torque. A ``collision_threshold`` below :data:`RESOLUTION_MULTIPLE` ``x res`` (so the error
stays within a quarter of the threshold) is refused (:func:`resolution_reasons`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List

from .discrete import second_order_transition_scalar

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


@dataclass(frozen=True)
class ObserverDynamics:
    """What :func:`detection_time` needs of the observer: order, gains, nominal period [s]."""

    order: int = 2
    Ka: float = 2000.0
    Kb: float = 0.045
    K1: float = 50.0
    dt: float = 0.002


def detection_time(tb: float, threshold: float, rate: float,
                   obs: ObserverDynamics = ObserverDynamics(), t_max: float = 5.0) -> float:
    """Time [s] from the start of a contact ramp ``d = rate t`` until the observer's reported
    estimate ``r - b`` exceeds ``threshold``, with the re-zero of time constant ``tb`` (0 = off)
    running until then; ``inf`` if not within ``t_max``."""
    dt = obs.dt
    alpha = -math.expm1(-dt / tb) if tb > 0.0 else 0.0
    if obs.order == 2:
        p11, p12, p21, p22 = second_order_transition_scalar(obs.Ka, obs.Kb, dt)
    else:
        f1 = math.exp(-obs.K1 * dt)
    e = r = b = 0.0
    for k in range(1, int(t_max / dt) + 1):
        d = rate * (k - 0.5) * dt            # the interval mean the observer sees
        if obs.order == 2:
            de, dr = e - obs.Kb * d, r - d
            e, r = obs.Kb * d + p11 * de + p12 * dr, d + p21 * de + p22 * dr
        else:
            r = d + f1 * (r - d)
        if r - b > threshold:
            return k * dt
        b += alpha * (r - b)
    return math.inf


def observer_delay(tb: float, threshold: float, rate: float,
                   obs: ObserverDynamics = ObserverDynamics()) -> float:
    """The re-zero's delay of the crossing [s]: :func:`detection_time` with ``tb`` minus
    without (``inf``: never within 5 s)."""
    return detection_time(tb, threshold, rate, obs) - detection_time(0.0, threshold, rate, obs)


def bias_time_constant_min(threshold: float, rate: float, max_delay: float,
                           obs: ObserverDynamics = ObserverDynamics()) -> float:
    """Smallest ``T_b`` [s] whose :func:`observer_delay` is at most ``max_delay`` [s]."""
    lo = hi = threshold / rate                 # below it not even a bare ramp gets through
    while observer_delay(hi, threshold, rate, obs) > max_delay and hi < 1e4:
        hi *= 2.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if observer_delay(mid, threshold, rate, obs) <= max_delay \
            else (mid, hi)
    return hi


def bias_reasons(tb: float, threshold: float, rate: float, max_delay: float,
                 obs: ObserverDynamics = ObserverDynamics()) -> List[str]:
    """Why ``bias_time_constant`` ``tb`` would hide a contact (empty when it does not)."""
    if tb <= 0.0 or not (threshold > 0.0 and rate > 0.0 and max_delay > 0.0):
        return []
    delay = observer_delay(tb, threshold, rate, obs)
    if delay <= max_delay:
        return []
    tmin = bias_time_constant_min(threshold, rate, max_delay, obs)
    what = 'never flag it' if math.isinf(delay) else f'delay its detection by {delay:.3g} s'
    return [f'bias_time_constant {tb:g} s would absorb a contact building up at '
            f'{rate:g} Nm/s (bias_contact_rate) and {what}, beyond bias_max_delay '
            f'{max_delay:g} s at collision_threshold {threshold:g} Nm: use >= {tmin:.3g} s '
            '(or 0 = off)']


def proposed_threshold(resolution: float) -> float:
    """The smallest ``collision_threshold`` [Nm] the resolution check accepts."""
    return RESOLUTION_MULTIPLE * resolution


def resolution_reasons(threshold: float, resolution: float,
                       source: str = 'torque_resolution') -> List[str]:
    """Why ``threshold`` [Nm] is too fine for a sensor of ``resolution`` [Nm] (0 = unknown);
    ``source`` says where the resolution comes from."""
    if resolution <= 0.0 or threshold >= proposed_threshold(resolution) * (1.0 - 1e-9):
        return []
    return [f'collision_threshold {threshold:g} Nm is below {RESOLUTION_MULTIPLE:g} x the '
            f'torque resolution {resolution:.4g} Nm ({source}): quantization alone '
            f'would flag contacts; use >= {proposed_threshold(resolution):.4g} Nm']
