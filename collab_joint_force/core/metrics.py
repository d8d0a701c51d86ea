"""Scores of force-tracking and observer runs from sampled time series (pure numpy, no ROS).

Every function takes plain arrays: ``t`` [s] strictly increasing sample times, signals on the
same grid. Forces are joint torques [Nm] as everywhere in the package. Definitions (``ef =
Fd - F`` the force error against the *true* contact force ``F``; ``[a, b]`` a closed window of
sample times; ``dt`` the sample period, taken as the median spacing of ``t``):

* :func:`mean_abs` ``mean |x|`` and :func:`rms` ``sqrt(mean x^2)`` over a window.
* :func:`band` the settling band ``tol(t) = max(rel |Fd(t)|, floor)``; the controller issue's
  band is ``rel = 5 %``, ``floor = 0.05 Nm``.
* :func:`overshoot` ``max(0, max_{t in w} (F - Fd))`` [Nm]: how far the force goes *above*
  the desired one (the paper's "overshoot reached Fe = -0.7 Nm" is ``ef = -0.7``, i.e. 0.7).
* :func:`overshoot_ratio` of a step response from ``y0`` to ``y1``: ``max(0, s (y_peak - y1))
  / |y1 - y0|`` with ``s = sign(y1 - y0)`` and ``y_peak`` the extreme of ``s y`` in the window.
* :func:`settling_time` the first sample time ``ts >= t0`` after which every sample up to
  ``t1`` is in the band, minus ``t0`` [s]; ``0`` if all are, ``inf`` if the last one is not.
  For a uniform grid that is ``t_last_out + dt - t0``.
* :func:`response_time` the first sample time ``>= t0`` that is in the band, minus ``t0``
  (``inf`` if none): the paper's "response time".
* :func:`recovery_times` the settling time after each change time ``c_i``, on ``[c_i,
  c_{i+1})`` (the last up to ``t1``): the worst of them is the scenario's ``recovery_s``.
* :func:`crossing_time` the first sample time in a window where ``|x| >= threshold``.
* :func:`detection_latency` ``t_flag - t_cross`` [s]: ``t_cross`` the first sample in the
  window where the true ``|tau_ext| >= threshold``, ``t_flag`` the first sample ``>= t_cross``
  where the flag is set (``inf`` if never; 0 if already set).
* :func:`rising_edges` the sample times where a boolean series goes from false to true.
* :func:`false_contacts` the rising edges of the flag (in the windows) at which the true
  ``|tau_ext|`` stayed below the threshold over the preceding ``lookback`` seconds.
* :func:`false_contact_s` the time [s] the flag is set (in the windows) while the true
  ``|tau_ext|`` has been below the threshold for more than ``lookback`` (the flag's release
  lag after a real contact is not a false contact): ``dt`` (the sample period) times the number
  of such samples. A false contact held for a minute counts 1 in :func:`false_contacts`, 60 s
  here.
* :func:`free_residual_peak` ``max |tau_hat - tau_ext|`` over the samples (in the windows)
  with the true ``|tau_ext|`` below the threshold: the estimate's worst free-motion error.
* :func:`flag_latency` ``t_edge - onset`` [s]: the first rising edge of a flag at or after a
  declared ``onset`` (a disturbance the scenario applies), ``inf`` if none: the collision's
  detection time.
* :func:`edge_count` the rising edges of a flag in the windows: ``false_collisions`` in a run
  (or window) where no collision is intended.
* :func:`contact_lost` the number of contact-loss events (``F > 0`` then ``F <= 0``) after
  ``t_from``.
* :func:`peak` ``max x`` over a window; :func:`std` the standard deviation over windows.
* :func:`ripple_rms` the RMS of the part of ``x`` above ``f_min`` in a window (Hann-windowed
  spectrum, the window's mean and slope removed first): a limit cycle of the contact loop
  (several Hz) apart from a surface moving at 1 Hz or slower.
* :func:`hold` a sample-and-hold of event samples (``times``, ``values``) onto ``t``.
"""

from __future__ import annotations

import math
from typing import Iterable, Optional, Sequence, Tuple, Union

import numpy as np

from collab_joint_force.core.arrays import ArrayLike

Window = Optional[Tuple[float, float]]

__all__ = ['band', 'contact_lost', 'crossing_time', 'detection_latency', 'edge_count',
           'false_contact_s', 'flag_latency', 'masks',
           'false_contacts', 'free_residual_peak', 'hold', 'mask', 'mean_abs', 'overshoot',
           'overshoot_ratio', 'peak', 'recovery_times', 'response_time', 'ripple_rms',
           'rising_edges', 'rms', 'sample_period', 'settling_time', 'std']


def _a(x: ArrayLike) -> np.ndarray:
    return np.asarray(x, dtype=float)


def sample_period(t: ArrayLike) -> float:
    """Median spacing of the sample times [s] (0 for fewer than two samples)."""
    t = _a(t)
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.0


def mask(t: ArrayLike, window: Window = None) -> np.ndarray:
    """Boolean mask of the samples with ``a <= t <= b`` (all samples when ``window`` is None)."""
    t = _a(t)
    if window is None:
        return np.ones(t.shape, dtype=bool)
    a, b = window
    return (t >= a - 1e-9) & (t <= b + 1e-9)


def _masks(t: np.ndarray, windows: Optional[Iterable[Tuple[float, float]]]) -> np.ndarray:
    if windows is None:
        return np.ones(t.shape, dtype=bool)
    m = np.zeros(t.shape, dtype=bool)
    for w in windows:
        m |= mask(t, w)
    return m


def masks(t: ArrayLike, windows: Optional[Iterable[Tuple[float, float]]]) -> np.ndarray:
    """The samples of ``t`` in any of the windows (all when None)."""
    return _masks(_a(t), None if windows is None else list(windows))


def mean_abs(t: ArrayLike, x: ArrayLike, window: Window = None) -> float:
    """``mean |x|`` over the window (nan when it holds no sample)."""
    sel = _a(x)[mask(t, window)]
    return float(np.mean(np.abs(sel))) if len(sel) else math.nan


def rms(t: ArrayLike, x: ArrayLike, window: Window = None) -> float:
    """``sqrt(mean x^2)`` over the window (nan when it holds no sample)."""
    sel = _a(x)[mask(t, window)]
    return float(np.sqrt(np.mean(sel ** 2))) if len(sel) else math.nan


def peak(t: ArrayLike, x: ArrayLike, window: Window = None) -> float:
    """``max x`` over the window (nan when it holds no sample)."""
    sel = _a(x)[mask(t, window)]
    return float(np.max(sel)) if len(sel) else math.nan


def std(t: ArrayLike, x: ArrayLike,
        windows: Optional[Iterable[Tuple[float, float]]] = None) -> float:
    """Standard deviation of ``x`` over the union of the windows (nan when empty)."""
    t = _a(t)
    sel = _a(x)[_masks(t, windows)]
    return float(np.std(sel)) if len(sel) else math.nan


def ripple_rms(t: ArrayLike, x: ArrayLike, window: Window = None,
               f_min: float = 2.5) -> float:
    """RMS of the content of ``x`` above ``f_min`` [Hz] over the window (nan if < 16 samples).

    ``x`` is detrended (least-squares line), Hann-windowed and transformed; the power of the
    bins at or above ``f_min`` is summed (Parseval) and rescaled by the window's mean square.
    """
    t = _a(t)
    m = mask(t, window)
    y = _a(x)[m]
    if len(y) < 16 or not np.all(np.isfinite(y)):
        return math.nan
    tt = t[m] - t[m][0]
    y = y - np.polyval(np.polyfit(tt, y, 1), tt)
    w = np.hanning(len(y))
    spec = np.fft.rfft(y * w)
    f = np.fft.rfftfreq(len(y), sample_period(t))
    power = np.abs(spec) ** 2
    power[1:] *= 2.0          # one-sided spectrum (the Nyquist bin counted twice: negligible)
    sel = power[f >= f_min].sum()
    return float(math.sqrt(sel / (len(y) ** 2 * np.mean(w ** 2))))


def band(fd: ArrayLike, rel: float = 0.05, floor: float = 0.05) -> np.ndarray:
    """Settling band ``max(rel |Fd|, floor)`` per sample [Nm]."""
    return np.maximum(rel * np.abs(_a(fd)), floor)


def overshoot(t: ArrayLike, force: ArrayLike, fd: ArrayLike, window: Window = None) -> float:
    """``max(0, max (F - Fd))`` over the window [Nm] (0 when the window is empty)."""
    d = (_a(force) - _a(fd))[mask(t, window)]
    return float(max(0.0, np.max(d))) if len(d) else 0.0


def overshoot_ratio(t: ArrayLike, y: ArrayLike, y0: float, y1: float,
                    window: Window = None) -> float:
    """Overshoot of a step from ``y0`` to ``y1`` as a fraction of the step (module docstring)."""
    if y1 == y0:
        raise ValueError('overshoot_ratio: the step y1 - y0 must not be zero')
    s = 1.0 if y1 > y0 else -1.0
    sel = s * _a(y)[mask(t, window)]
    if not len(sel):
        return 0.0
    return float(max(0.0, np.max(sel) - s * y1) / abs(y1 - y0))


def settling_time(t: ArrayLike, err: ArrayLike, tol: Union[float, ArrayLike], t0: float,
                  t1: Optional[float] = None) -> float:
    """Time from ``t0`` until ``|err| <= tol`` holds for good (up to ``t1``) [s]; inf if never."""
    t, err = _a(t), _a(err)
    tol = np.broadcast_to(_a(tol), t.shape)
    sel = mask(t, (t0, math.inf if t1 is None else t1))
    ts, out = t[sel], np.abs(err[sel]) > tol[sel]
    if not len(ts):
        return math.inf
    if out[-1]:
        return math.inf
    idx = np.nonzero(out)[0]
    if not len(idx):
        return 0.0
    return float(ts[idx[-1] + 1] - t0)


def response_time(t: ArrayLike, err: ArrayLike, tol: Union[float, ArrayLike], t0: float,
                  t1: Optional[float] = None) -> float:
    """Time from ``t0`` to the first sample with ``|err| <= tol`` [s]; inf if none."""
    t, err = _a(t), _a(err)
    tol = np.broadcast_to(_a(tol), t.shape)
    sel = mask(t, (t0, math.inf if t1 is None else t1))
    idx = np.nonzero(np.abs(err[sel]) <= tol[sel])[0]
    return float(t[sel][idx[0]] - t0) if len(idx) else math.inf


def recovery_times(t: ArrayLike, err: ArrayLike, tol: Union[float, ArrayLike],
                   changes: Sequence[float], t1: Optional[float] = None) -> list:
    """Settling time after each change ``c_i`` within ``[c_i, c_{i+1})`` (the last to ``t1``)."""
    t = _a(t)
    end = float(t[-1]) if t1 is None else t1
    out = []
    for i, c in enumerate(changes):
        stop = changes[i + 1] - 1e-6 if i + 1 < len(changes) else end
        out.append(settling_time(t, err, tol, c, stop))
    return out


def crossing_time(t: ArrayLike, x: ArrayLike, threshold: float,
                  window: Window = None) -> float:
    """First sample time in the window with ``|x| >= threshold`` (nan if none)."""
    t = _a(t)
    sel = mask(t, window)
    idx = np.nonzero(np.abs(_a(x)[sel]) >= threshold)[0]
    return float(t[sel][idx[0]]) if len(idx) else math.nan


def detection_latency(t: ArrayLike, true_tau: ArrayLike, flag: ArrayLike, threshold: float,
                      window: Window = None) -> float:
    """``t_flag - t_cross`` [s] (module docstring); nan without a crossing, inf if never set."""
    t = _a(t)
    t_cross = crossing_time(t, true_tau, threshold, window)
    if math.isnan(t_cross):
        return math.nan
    f = np.asarray(flag, dtype=bool)
    idx = np.nonzero(f & (t >= t_cross - 1e-9))[0]
    return float(t[idx[0]] - t_cross) if len(idx) else math.inf


def rising_edges(t: ArrayLike, flag: ArrayLike) -> np.ndarray:
    """Sample times where ``flag`` goes from false to true (a flag set at the first sample
    counts as an edge there)."""
    f = np.asarray(flag, dtype=bool)
    prev = np.concatenate(([False], f[:-1]))
    return _a(t)[f & ~prev]


def flag_latency(t: ArrayLike, flag: ArrayLike, onset: float) -> float:
    """``t_edge - onset`` [s]: the first rising edge of ``flag`` at or after ``onset``
    (``inf`` if none; a flag already set at ``onset`` does not count: its edge came before)."""
    edges = rising_edges(t, flag)
    edges = edges[edges >= onset - 1e-9]
    return float(edges[0] - onset) if len(edges) else math.inf


def edge_count(t: ArrayLike, flag: ArrayLike,
               windows: Optional[Iterable[Tuple[float, float]]] = None) -> int:
    """Rising edges of ``flag`` in the windows (all of the run when None)."""
    edges = rising_edges(t, flag)
    return int(np.count_nonzero(_masks(edges, None if windows is None else list(windows))))


def false_contacts(t: ArrayLike, flag: ArrayLike, true_tau: ArrayLike, threshold: float,
                   windows: Optional[Iterable[Tuple[float, float]]] = None,
                   lookback: float = 0.1) -> int:
    """Rising edges of ``flag`` in the windows with ``|true_tau| < threshold`` over the
    preceding ``lookback`` seconds (no real contact to explain them)."""
    t, tau = _a(t), np.abs(_a(true_tau))
    f = np.asarray(flag, dtype=bool)
    edges = rising_edges(t, f)
    if windows is not None:
        windows = list(windows)
        edges = edges[_masks(edges, windows)]
    count = 0
    for te in edges:
        sel = (t >= te - lookback - 1e-9) & (t <= te + 1e-9)
        if not np.any(tau[sel] >= threshold):
            count += 1
    return count


def false_contact_s(t: ArrayLike, flag: ArrayLike, true_tau: ArrayLike, threshold: float,
                    windows: Optional[Iterable[Tuple[float, float]]] = None,
                    lookback: float = 0.1) -> float:
    """Time [s] flagged with ``|true_tau| < threshold`` for more than ``lookback`` [s], in the
    windows (module docstring)."""
    t = _a(t)
    last_above = np.maximum.accumulate(np.where(np.abs(_a(true_tau)) >= threshold, t, -np.inf))
    sel = np.asarray(flag, dtype=bool) & (t - last_above > lookback + 1e-9) & _masks(t, windows)
    return float(np.count_nonzero(sel) * sample_period(t))


def free_residual_peak(t: ArrayLike, est: ArrayLike, true_tau: ArrayLike, threshold: float,
                       windows: Optional[Iterable[Tuple[float, float]]] = None) -> float:
    """``max |est - true_tau|`` [Nm] where ``|true_tau| < threshold`` in the windows (nan when
    there is no such sample; samples without an estimate, nan, are skipped)."""
    t, tau = _a(t), _a(true_tau)
    err = np.abs(_a(est) - tau)
    sel = (np.abs(tau) < threshold) & _masks(t, windows) & np.isfinite(err)
    return float(np.max(err[sel])) if np.any(sel) else math.nan


def contact_lost(t: ArrayLike, force: ArrayLike, t_from: float,
                 window: Window = None) -> int:
    """Number of contact-loss events (``F > 0`` followed by ``F <= 0``) at times >= ``t_from``
    (within the window when given)."""
    t = _a(t)
    sel = (t >= t_from - 1e-9) & mask(t, window)
    on = _a(force)[sel] > 0.0
    if not len(on):
        return 0
    return int(np.count_nonzero(on[:-1] & ~on[1:]))


def hold(t: ArrayLike, times: ArrayLike, values: ArrayLike, initial: float = 0.0) -> np.ndarray:
    """Sample-and-hold of events (``times`` nondecreasing, ``values``) on the grid ``t``: the
    value of the last event at or before each ``t`` (``initial`` before the first)."""
    t, times, values = _a(t), _a(times), _a(values)
    if not len(times):
        return np.full(t.shape, float(initial))
    idx = np.searchsorted(times, t + 1e-9, side='right') - 1
    return np.where(idx >= 0, values[np.clip(idx, 0, None)], initial).astype(float)
