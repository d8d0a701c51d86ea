"""The force law's tuning harness: plant + observer + controller in closed loop, no ROS.

The shipped defaults of :class:`~collab_joint_force.core.law.controller.ImpedanceConfig` were
chosen with it (the ``adaptive`` law against the paper's law read literally and the constant
baseline, one set of gains on every surface). Run:
``python -m collab_joint_force.tuning [--json] [--model simple]``.
Plant (``core.plant``: flexible joint, drive position servo, encoders, torque noise and
quantization) + surface (``core.environment``) + second-order momentum observer with its
contact detection (``core.observer``, paper gains, threshold 0.08 Nm) +
:class:`ImpedanceController`, all at the controller period T = 2 ms.  ``--model simple``
swaps plant and observer for the ideal-ish model of the unit tests (second-order 30 Hz servo,
true force through a 2nd-order 44.7 rad/s filter + 0.01 Nm noise).

Every scenario runs for three variants (``controller_config``: the shipped ``adaptive`` law,
the paper's law read ``literal``-ly and the ``constant`` baseline) with the controller's
nominal ``Kv`` wrong by ``--kv-factor`` (default x5 and x0.2, i.e. too stiff and too soft)
and the same gains on every surface.  The
link starts 1 mm (at the link end) before the surface and the free-motion reference approaches
it at 2.5 mm/s.  Metrics are taken against the TRUE contact force ``F``, ``ef = Fd - F``:

* ``static_*``: ``ss_mean_abs_ef`` over the last 1 s, ``settle_s`` from the first contact
  (``F > 0``) to the last exit of ``|ef| <= max(5% Fd, 0.05 Nm)``, ``overshoot`` max(F - Fd).
* ``sine_*`` (paper 4.2): ``Fd = 2.9 + sin(pi (t - 1))`` from t = 1 s, ``rms_ef`` on [1, 5] s.
* ``stiffness`` (paper 4.3, eq. 16): 10000 -> 8000 -> 2000 N/m at t = 2, 3 s, Fd = 3 Nm:
  ``overshoot`` max(F - Fd) after 2 s, ``recovery_s`` the longest time to re-enter the band.
* ``moving_*``: surface ``qe0 + A sin(2 pi f (t - 1))``, 2000 N/m, Fd = 2.9 Nm,
  ``mean_abs_ef`` over the motion, ``contact_lost`` any F = 0 after the first contact.
* ``release``: the surface vanishes at t = 2 s with Fd = 2.9 Nm: ``extra_travel`` of the
  command [rad] and ``back_free`` (free motion again at the end); not a paper target.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any, Optional

import numpy as np

from collab_joint_force.core.sim.environment import Surface
from collab_joint_force.core.law.controller import ImpedanceController
from collab_joint_force.core.law.config import ImpedanceConfig

DT = 0.002
L = 0.25
QE0 = 0.3                 # surface position [rad]
GAP = 0.004               # initial gap [rad] (1 mm at the link end)
V_APP = 0.01              # approach speed [rad/s] (2.5 mm/s at the link end)
Q_REF_END = QE0 + 0.01    # the free-motion reference stops 2.5 mm inside the surface


def scenarios() -> list[dict]:
    """The evaluation scenarios with their targets (``None``: report only)."""
    out = []
    for name, kv, fd, ov in (('soft', 2000.0, 0.2, 0.05), ('medium', 10000.0, 0.8, 0.05),
                             ('stiff', 100000.0, 2.9, 0.25)):
        out.append(dict(name=f'static_{name}', kind='static', kv=kv, qe=QE0, fd=fd, T=3.0,
                        targets=dict(ss_mean_abs_ef=0.03, settle_s=0.5, overshoot=ov)))
    sine = {'type': 'sine', 'offset': 2.9, 'amplitude': 1.0, 'freq_hz': 0.5, 'start': 1.0}
    for kv, rms in ((10000.0, 0.07), (2000.0, 0.3)):
        out.append(dict(name=f'sine_{int(kv)}', kind='sine', kv=kv, qe=QE0, fd=sine, T=5.0,
                        targets=dict(rms_ef=rms), half_of_baseline=('rms_ef',)))
    steps = {'type': 'steps', 'times': [2.0, 3.0], 'values': [8000.0, 2000.0],
             'initial': 10000.0}
    out.append(dict(name='stiffness', kind='stiffness', kv=steps, kv0=10000.0, qe=QE0, fd=3.0,
                    T=4.5, targets=dict(overshoot=0.05, recovery_s=0.4),
                    half_of_baseline=('overshoot', 'recovery_s')))
    for deg, hz, tgt in ((0.5, 0.2, dict(mean_abs_ef=0.15)), (1.0, 0.2, dict(mean_abs_ef=0.3)),
                         (2.0, 0.5, dict(contact_lost=0))):
        qe = {'type': 'sine', 'offset': QE0, 'amplitude': math.radians(deg), 'freq_hz': hz,
              'start': 1.0}
        out.append(dict(name=f'moving_{deg:g}deg_{hz:g}Hz', kind='moving', kv=2000.0, qe=qe,
                        fd=2.9, T=1.0 + max(1.0 / hz, 4.0), targets=tgt))
    gone = {'type': 'steps', 'times': [2.0], 'values': [0.0], 'initial': 10000.0}
    out.append(dict(name='release', kind='release', kv=gone, kv0=10000.0, qe=QE0, fd=2.9,
                    T=3.5, targets={}))
    return out


class SimpleModel:
    """Ideal-ish loop of the unit tests: 30 Hz servo, filtered true force + noise, threshold."""

    def __init__(self, surface: Surface, q0: float, seed: int = 0, wn_obs: float = 44.7,
                 noise: float = 0.01, threshold: float = 0.08) -> None:
        self.surface, self.q, self.v, self.t = surface, q0, 0.0, 0.0
        self.y = self.yd = 0.0
        self.wn_s, self.wn_o, self.noise, self.thr = 2 * math.pi * 30.0, wn_obs, noise, threshold
        self.flag = False
        self.rng = np.random.default_rng(seed)
        self.res = 2 * math.pi / 2 ** 19

    def step(self, dt: float, q_cmd: float) -> tuple[float, float, float, bool, float]:
        h = dt / 10
        for _ in range(10):
            tau = self.surface.contact(self.t, self.q, self.v).tau_ext
            self.v += (self.wn_s ** 2 * (q_cmd - self.q) - 1.4 * self.wn_s * self.v) * h
            self.q += self.v * h
            self.yd += (self.wn_o ** 2 * (tau - self.y) - 2.0 * self.wn_o * self.yd) * h
            self.y += self.yd * h
            self.t += h
        r = self.y + self.noise * self.rng.standard_normal()
        self.flag = abs(r) > (0.5 * self.thr if self.flag else self.thr)
        f = self.surface.contact(self.t, self.q, self.v).force
        return round(self.q / self.res) * self.res, self.v, r, self.flag, f


class PlantModel:
    """``core.plant`` + ``core.observer`` (second order, paper gains) + contact detection."""

    def __init__(self, surface: Surface, q0: float, seed: int = 0,
                 threshold: float = 0.08) -> None:
        from collab_joint_force.core.observer.momentum import (ContactParams, MomentumObserver,
                                                               ObserverParams)
        from collab_joint_force.core.sim.plant import FlexibleJointPlant, PlantConfig
        pc = PlantConfig()
        self.plant = FlexibleJointPlant(pc, surface, seed=seed)
        self.plant.reset(q0)
        op = ObserverParams(friction_fc=pc.link_coulomb, friction_fv=pc.link_viscous,
                            friction_v_eps=pc.friction_smoothing)
        self.obs = MomentumObserver(pc.link_model(), op, ContactParams(threshold=threshold))
        m = self.plant.measure()
        self.obs.step(m.t, [m.position], [m.velocity], [m.effort])

    def step(self, dt: float, q_cmd: float) -> tuple[float, float, float, bool, float]:
        self.plant.step(dt, q_cmd)
        m = self.plant.measure()
        res = self.obs.step(m.t, [m.position], [m.velocity], [m.effort])
        return (m.position, m.velocity, float(res.r[0]), bool(res.contact[0]),
                self.plant.truth().contact_force)


LAWS = ('adaptive', 'literal', 'constant')


def controller_config(law: str, kv_nominal: float, **over: Any) -> ImpedanceConfig:
    """The configuration of each variant; the same gains for every surface.

    ``adaptive``: the shipped law (defaults).  ``literal``: the paper's eqs. 11-14 with
    Duan's adaptive damping read literally: fixed M = 1.2, B = 45, reference from the nominal
    ``Kv``, no lag compensation.  ``constant``: the Jung/Hsia/Bonitz-Seraji baseline with the
    same M, B.  The fixed-gain variants are rated for 1e4 N/m (``k_env_max``): ``check_params``
    rejects them for stiffer surfaces, the bench runs them there anyway.
    """
    if law == 'constant':
        cfg = ImpedanceConfig(law='constant', lag_comp='none', Kv=kv_nominal, k_env_max=1.0e4)
    elif law == 'literal':
        cfg = ImpedanceConfig(law='adaptive', schedule=False, lag_comp='none', Kv=kv_nominal,
                              k_env_max=1.0e4)
    else:
        cfg = ImpedanceConfig(law='adaptive', Kv=kv_nominal)
    return cfg.replace(**over) if over else cfg


def run(sc: dict, law: str, model: str = 'plant', kv_factor: float = 5.0, seed: int = 0,
        **over: Any) -> dict:
    """Simulate one scenario; returns time series (t, F, fd, q_cmd, phase, k_gain)."""
    surface = Surface(position=sc['qe'], stiffness=sc['kv'], length=L, side=1)
    q0 = QE0 - GAP
    mdl = SimpleModel(surface, q0, seed) if model == 'simple' else PlantModel(surface, q0, seed)
    kv_nom = sc.get('kv0', sc['kv'] if isinstance(sc['kv'], float) else 10000.0) * kv_factor
    ctl = ImpedanceController(controller_config(law, kv_nom, **over), 1, link_length=L, side=1)
    ctl.reset([q0])
    from collab_joint_force.core.sim.profiles import Profile
    fd_p = Profile.from_spec(sc['fd'])
    n = int(round(sc['T'] / DT))
    t = np.arange(1, n + 1) * DT
    tr = {k: np.zeros(n) for k in ('F', 'fd', 'q_cmd', 'phase', 'k_gain')}
    q, qd, r, flag = q0, 0.0, 0.0, False
    for i in range(n):
        fd = fd_p(i * DT)
        q_ref = min(q0 + V_APP * i * DT, Q_REF_END)
        q_cmd, st = ctl.step(DT, q, qd, r, flag, fd, q_ref)
        q, qd, r, flag, f = mdl.step(DT, float(q_cmd[0]))
        tr['F'][i], tr['fd'][i], tr['q_cmd'][i] = f, fd_p(t[i]), q_cmd[0]
        tr['phase'][i], tr['k_gain'][i] = st.phase[0], st.k_gain[0]
    tr['t'] = t
    return tr


def _band_exit(t: np.ndarray, ef: np.ndarray, tol: np.ndarray, t0: float, t1: float) -> float:
    sel = (t >= t0) & (t < t1)
    out = np.nonzero(np.abs(ef[sel]) > tol[sel])[0]
    return float(t[sel][out[-1]] - t0 + DT) if len(out) else 0.0


def score(sc: dict, tr: dict) -> dict:
    """Metrics of one run (module docstring)."""
    t, f, fd = tr['t'], tr['F'], tr['fd']
    ef = fd - f
    tol = np.maximum(0.05 * fd, 0.05)
    touched = np.nonzero(f > 0.0)[0]
    if not len(touched):
        return {'contact': 0}
    t_on = t[touched[0]]
    kind = sc['kind']
    if kind == 'static':
        return dict(ss_mean_abs_ef=float(np.mean(np.abs(ef[t > t[-1] - 1.0]))),
                    settle_s=_band_exit(t, ef, tol, t_on, t[-1] + 1.0),
                    overshoot=float(max(0.0, np.max(f[touched[0]:] - fd[touched[0]:]))))
    if kind == 'sine':
        return dict(rms_ef=float(np.sqrt(np.mean(ef[t >= 1.0] ** 2))))
    if kind == 'stiffness':
        rec = max(_band_exit(t, ef, tol, 2.0, 3.0), _band_exit(t, ef, tol, 3.0, t[-1] + 1.0))
        return dict(overshoot=float(max(0.0, np.max(f[t >= 2.0] - fd[t >= 2.0]))),
                    recovery_s=rec)
    if kind == 'moving':
        sel = t >= 1.0
        return dict(mean_abs_ef=float(np.mean(np.abs(ef[sel]))),
                    contact_lost=int(np.any(f[t >= t_on + 0.2] <= 0.0)))
    q_rel = tr['q_cmd'][np.searchsorted(t, 2.0)]
    return dict(extra_travel=float(np.max(tr['q_cmd'][t >= 2.0] - q_rel)),
                back_free=int(tr['phase'][-1] == 0))


def evaluate(model: str = 'plant', kv_factors: tuple = (5.0, 0.2), seed: int = 0,
             names: Optional[list[str]] = None, **over: Any) -> list[dict]:
    rows = []
    for sc in scenarios():
        if names and sc['name'] not in names:
            continue
        for kvf in kv_factors:
            res = {law: score(sc, run(sc, law, model, kvf, seed,
                                      **(over if law == 'adaptive' else {})))
                   for law in LAWS}
            checks = {}
            for key, lim in sc['targets'].items():
                checks[key] = res['adaptive'].get(key, math.inf) <= lim
            for key in sc.get('half_of_baseline', ()):
                checks[f'{key}<=0.5*baseline'] = (res['adaptive'][key]
                                                  <= 0.5 * res['constant'][key])
            rows.append(dict(scenario=sc['name'], kv_factor=kvf, targets=sc['targets'],
                             met=checks, **res))
    _aggregate(rows)
    return rows


def _aggregate(rows: list[dict]) -> None:
    """Averages the issue asks for over the static surfaces (per kv factor)."""
    for kvf in sorted({r['kv_factor'] for r in rows}):
        st = [r for r in rows if r['scenario'].startswith('static_') and r['kv_factor'] == kvf]
        if len(st) == 3:
            avg = {law: {k: float(np.mean([r[law][k] for r in st]))
                         for k in ('ss_mean_abs_ef', 'settle_s')} for law in LAWS}
            m = avg['adaptive']
            rows.append(dict(scenario='static_avg', kv_factor=kvf,
                             targets=dict(ss_mean_abs_ef=0.015, settle_s=0.3),
                             met={'ss_mean_abs_ef': m['ss_mean_abs_ef'] <= 0.015,
                                  'settle_s': m['settle_s'] <= 0.3}, **avg))


def cost_per_step(n: int = 1, steps: int = 2000, repeats: int = 9) -> float:
    """Wall time of one ``ImpedanceController.step`` in contact [us]: the best of ``repeats``
    runs of ``steps`` cycles (the least disturbed by other load on the machine)."""
    runs = []
    for _ in range(repeats):
        ctl = ImpedanceController(ImpedanceConfig(), n)
        ctl.reset(np.zeros(n))
        rng = np.random.default_rng(0)
        tau = -0.5 - 0.01 * rng.standard_normal((steps, n))
        q, qd, flag, fd, qr = np.zeros(n), np.zeros(n), np.ones(n, bool), np.ones(n), np.zeros(n)
        step = ctl.step
        t0 = time.perf_counter()
        for k in range(steps):
            step(DT, q, qd, tau[k], flag, fd, qr)
        runs.append((time.perf_counter() - t0) / steps * 1e6)
    return float(np.min(runs))


def _fmt(v: Any) -> str:
    return f'{v:.4g}' if isinstance(v, float) else str(v)


def print_table(rows: list[dict], out: Any = sys.stdout) -> None:
    print(f'{"scenario":<21}{"Kv x":>5}  {"metric":<15}{"adaptive":>10}{"literal":>10}'
          f'{"constant":>10}{"target":>8}  met', file=out)
    for r in rows:
        for key, val in r['adaptive'].items():
            tgt = r['targets'].get(key)
            ok = r['met'].get(key)
            half = r['met'].get(f'{key}<=0.5*baseline')
            mark = '' if ok is None else ('yes' if ok else 'NO')
            if half is not None:
                mark += (' ' if mark else '') + ('half:yes' if half else 'half:NO')
            print(f'{r["scenario"]:<21}{r["kv_factor"]:>5g}  {key:<15}{_fmt(val):>10}'
                  f'{_fmt(r["literal"].get(key, "-")):>10}'
                  f'{_fmt(r["constant"].get(key, "-")):>10}'
                  f'{_fmt(tgt) if tgt is not None else "-":>8}  {mark}', file=out)


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--model', choices=('plant', 'simple'), default='plant')
    ap.add_argument('--kv-factor', type=float, action='append', dest='kv_factors')
    ap.add_argument('--scenario', action='append', dest='names')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    rows = evaluate(a.model, tuple(a.kv_factors or (5.0, 0.2)), a.seed, a.names)
    cost = {f'n={n}': cost_per_step(n) for n in (1, 3)}
    if a.json:
        print(json.dumps(dict(model=a.model, rows=rows, cost_us_per_step=cost), indent=1))
    else:
        print_table(rows)
        print('cost per step [us]: ' + ', '.join(f'{k}: {v:.1f}' for k, v in cost.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
