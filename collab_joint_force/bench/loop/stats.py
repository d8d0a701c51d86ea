"""Figures of one loop run from the probe's timestamps (:mod:`.probe`, :mod:`.floor`).

All times are CLOCK_REALTIME ns. Only ticks stamped inside the measurement window
``[t0, t1)`` count; the warm-up before it and the shutdown after it do not.

* ``rate_ratio``: ticks in the window / (window length x requested rate).
* period error: ``|stamp[k+1] - stamp[k] - T|`` over consecutive ticks in the window.
* latency of tick k: the bridge's command callback for the command computed from tick k's
  joint state (matched exactly, see :mod:`.probe`) minus tick k's stamp; first arrival.
* a miss: tick k's command did not reach the bridge's callback before tick k+1's stamp (late,
  or never); ``miss_ratio`` = misses / ticks (the window's last tick is judged by the tick
  after the window).
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional

import numpy as np


def _pct(x: np.ndarray, q: float) -> Optional[float]:
    return float(np.percentile(x, q)) if len(x) else None


def _lookup(keys: np.ndarray, values: np.ndarray, want: np.ndarray) -> np.ndarray:
    """``values`` at the first occurrence of each of ``want`` in ``keys``; -1 where absent."""
    out = np.full(len(want), -1, dtype=np.int64)
    if len(keys) == 0 or len(want) == 0:
        return out
    uk, first = np.unique(keys, return_index=True)
    pos = np.clip(np.searchsorted(uk, want), 0, len(uk) - 1)
    hit = uk[pos] == want
    out[hit] = values[first[pos[hit]]]
    return out


def command_keys(rec: Mapping[str, np.ndarray]) -> np.ndarray:
    """The joint-state stamp each command received by the bridge answers (-1: unknown)."""
    if 'bridge.cmd_key' in rec:                      # the floor echoes the stamp itself
        return np.asarray(rec['bridge.cmd_key'], dtype=np.int64)
    seq = np.asarray(rec['bridge.cmd_seq'], dtype=np.int64)
    published = np.asarray(rec['controller.key'], dtype=np.int64)
    out = np.full(len(seq), -1, dtype=np.int64)
    ok = (seq >= 0) & (seq < len(published))
    out[ok] = published[seq[ok]]
    return out


def loop_figures(rec: Mapping[str, np.ndarray], rate: float, t0: int, t1: int
                 ) -> Dict[str, Any]:
    """The contract's figures of one run (module docstring) plus a latency breakdown."""
    period = 1.0 / rate
    tick = np.asarray(rec['bridge.tick'], dtype=np.int64)
    idx = np.nonzero((tick >= t0) & (tick < t1))[0]
    n = len(idx)
    res: Dict[str, Any] = {'ticks': int(n), 'window_s': (t1 - t0) * 1e-9}
    res['rate_ratio'] = n / ((t1 - t0) * 1e-9 * rate) if t1 > t0 else None
    err = np.abs(np.diff(tick[idx]) * 1e-9 - period) if n > 1 else np.zeros(0)
    res.update(period_err_p50_s=_pct(err, 50), period_err_p99_s=_pct(err, 99),
               period_err_max_s=float(err.max()) if len(err) else None)
    keys = command_keys(rec)
    cb = np.asarray(rec['bridge.cmd_cb'], dtype=np.int64)
    arrive = _lookup(keys, cb, tick[idx])               # first arrival (cb is in order)
    judged = idx[idx + 1 < len(tick)]
    nxt = tick[judged + 1]
    on_time = (arrive[:len(judged)] >= 0) & (arrive[:len(judged)] < nxt)
    res['miss_ratio'] = 1.0 - float(on_time.mean()) if len(judged) else None
    res['lost_ratio'] = float(np.mean(arrive < 0)) if n else None
    lat = (arrive[arrive >= 0] - tick[idx][arrive >= 0]) * 1e-9
    res.update(latency_p50_s=_pct(lat, 50), latency_p99_s=_pct(lat, 99),
               latency_max_s=float(lat.max()) if len(lat) else None)
    for k in ('p50', 'p99', 'max'):
        v = res[f'latency_{k}_s']
        res[f'latency_{k}_period'] = None if v is None else v / period
    res['breakdown_us'] = breakdown(rec, tick[idx], arrive)
    return res


def breakdown(rec: Mapping[str, np.ndarray], stamps: np.ndarray, arrive: np.ndarray
              ) -> Dict[str, Dict[str, float]]:
    """Median / p99 [us] of each leg of the loop, for ticks answered in the window."""
    if 'observer.in_key' not in rec:
        return {}
    ok = arrive >= 0
    s = stamps[ok]

    def at(prefix: str, key: str, val: str) -> np.ndarray:
        return _lookup(np.asarray(rec[f'{prefix}.{key}']), np.asarray(rec[f'{prefix}.{val}']),
                       s)
    tick = np.asarray(rec['bridge.tick'])
    pre = _lookup(tick, np.asarray(rec['bridge.pre']), s)
    pub = _lookup(tick, np.asarray(rec['bridge.pub']), s)
    obs_in = at('observer', 'in_key', 'in')
    obs_pre, obs_out = at('observer', 'out_key', 'pre'), at('observer', 'out_key', 'out')
    js_in, et_in = at('controller', 'js_key', 'js_in'), at('controller', 'et_key', 'et_in')
    ctrl_pre, ctrl_out = at('controller', 'key', 'pre'), at('controller', 'key', 'out')
    # stamp -> publish call -> return -> next callback entry ...; a publish returns after
    # the DDS has handed the sample on, so the receiver may start before it returns: the
    # "delivery" legs run from the publish call to the receiving callback
    legs = {
        'bridge_tick_to_publish': (s, pre),
        'bridge_publish_call': (pre, pub),
        'delivery_bridge_to_observer': (pre, obs_in),
        'observer_compute': (obs_in, obs_pre),
        'observer_publish_call': (obs_pre, obs_out),
        'delivery_observer_to_controller': (obs_pre, et_in),
        'delivery_bridge_to_controller_js': (pre, js_in),
        'controller_compute': (np.maximum(js_in, et_in), ctrl_pre),
        'controller_publish_call': (ctrl_pre, ctrl_out),
        'delivery_controller_to_bridge': (ctrl_pre, arrive[ok]),
    }
    out = {}
    for name, (a, b) in legs.items():
        good = (a >= 0) & (b >= 0)
        d = (b[good] - a[good]) * 1e-3
        if len(d):
            out[name] = {'p50': round(float(np.median(d)), 1),
                         'p99': round(float(np.percentile(d, 99)), 1)}
    return out


def cpu_ticks(pid: int) -> Optional[int]:
    """utime + stime of ``pid`` (all threads) in clock ticks, from /proc/<pid>/stat."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
        return int(fields[11]) + int(fields[12])
    except (OSError, IndexError, ValueError):
        return None
