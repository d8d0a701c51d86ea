"""PNG plots of the runs, the paper's Figs. 5-7 and 13-16 redrawn from the bags (matplotlib Agg).

* observer scenario (Fig. 5): true vs estimated external torque of both observers with the
  collision threshold, the estimation error, the contact flags;
* force scenarios (Figs. 6, 7, 13-16): desired vs actual (true) contact force, ours and the
  baseline overlaid; the force error; the true stiffness and our online estimate; the position
  command, the link angle, the reference and the surface;
* ``still_overview.png`` (Figs. 13-14): the nine still surfaces side by side.
"""

from __future__ import annotations

import math
import pathlib
from typing import Dict, Optional

import numpy as np

from collab_joint_force.scenarios.measures import Series
from collab_joint_force.scenarios.spec import Scenario

OURS, BASE, TRUE = 'tab:blue', 'tab:orange', 'black'


def _plt() -> object:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _label(sc: Scenario, variant: str) -> str:
    role = sc.role(variant)
    return f'{variant} ({role})' if role else variant


def _color(sc: Scenario, variant: str) -> str:
    return OURS if variant == sc.ours else BASE


def _title(sc: Scenario) -> str:
    return f'{sc.name} ({sc.section})\n{sc.title}'


def _order(sc: Scenario, runs: Dict[str, Series]) -> list:
    """Baseline first, ours on top."""
    return sorted(runs, key=lambda v: (v == sc.ours, v))


def plot_observer(sc: Scenario, runs: Dict[str, Series], path: pathlib.Path,
                  threshold: float) -> None:
    """Fig. 5: estimated vs true torque with the threshold, zooms on the onsets, the
    estimation error, the contact flags."""
    plt = _plt()
    fig = plt.figure(figsize=(10, 11))
    gs = fig.add_gridspec(4, 2, height_ratios=[3, 2.2, 2, 1])
    top = fig.add_subplot(gs[0, :])
    zooms = [fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])]
    err = fig.add_subplot(gs[2, :], sharex=top)
    flags = fig.add_subplot(gs[3, :], sharex=top)
    any_run = next(iter(runs.values()))
    onsets = _onsets(any_run, threshold)
    for a in [top] + zooms:
        if any_run.tau_true is not None:
            a.plot(any_run.t, any_run.tau_true, color=TRUE, ls='--', lw=1.2,
                   label='true external torque')
        for v in _order(sc, runs):
            s = runs[v]
            a.plot(s.t, s.est, color=_color(sc, v), lw=1.0, label=f'estimate, {_label(sc, v)}')
        for sign in (1, -1):
            a.axhline(sign * threshold, color='tab:red', ls=':', lw=1.0,
                      label=f'threshold +-{threshold:g} Nm' if sign > 0 else None)
    for v in _order(sc, runs):
        s = runs[v]
        if s.tau_true is not None:
            err.plot(s.t, s.est - s.tau_true, color=_color(sc, v), lw=0.8, label=_label(sc, v))
        flags.step(s.t, s.flag.astype(float) * (1.0 if v == sc.ours else 0.9), where='post',
                   color=_color(sc, v), label=_label(sc, v))
    for a, t0 in zip(zooms, onsets):
        a.set_xlim(t0 - 0.02, t0 + 0.12)
        a.set_ylim(-0.3, 3.4 if t0 < 2.5 else 1.2)
        a.set_title(f'zoom: onset at {t0:.3f} s', fontsize=9)
        a.set_xlabel('time [s]')
    for a in zooms[len(onsets):]:
        a.set_visible(False)
    top.set_ylabel('torque [Nm]')
    top.set_title(_title(sc), fontsize=10)
    zooms[0].set_ylabel('torque [Nm]')
    err.set_ylabel('estimate - true [Nm]')
    flags.set_ylabel('contact flag')
    flags.set_yticks([0, 1])
    flags.set_xlabel('time [s]')
    for a in [top, err, flags] + zooms:
        a.grid(alpha=0.3)
    for a in (top, err, flags):
        a.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _onsets(s: Series, threshold: float) -> list:
    """Times the true torque first crosses the threshold after being below it (two at most)."""
    if s.tau_true is None:
        return []
    above = np.abs(s.tau_true) >= threshold
    idx = np.nonzero(above[1:] & ~above[:-1])[0] + 1
    return [float(s.t[i]) for i in idx[:2]]


def plot_force(sc: Scenario, runs: Dict[str, Series], path: pathlib.Path) -> None:
    """Figs. 6, 7, 13-16: force tracking, force error, stiffness, position."""
    plt = _plt()
    fig, ax = plt.subplots(4, 1, figsize=(10, 11), sharex=True,
                           gridspec_kw={'height_ratios': [3, 2, 1.6, 2]})
    first = runs[_order(sc, runs)[-1]]
    ax[0].plot(first.t, first.fd, color=TRUE, ls='--', lw=1.2, label='desired force Fd')
    for v in _order(sc, runs):
        s = runs[v]
        c = _color(sc, v)
        ax[0].plot(s.t, s.force, color=c, lw=1.0, label=f'contact force, {_label(sc, v)}')
        ef = np.where((s.phase == 0.0) & (s.force <= 0.0), np.nan, s.ef)   # free motion: none
        ax[1].plot(s.t, ef, color=c, lw=0.9, label=f'ef = Fd - F in contact, {_label(sc, v)}')
        if np.any(np.isfinite(s.k_est)):
            ax[2].plot(s.t, s.k_est, color=c, lw=1.0, label=f'stiffness estimate, '
                                                            f'{_label(sc, v)}')
        ax[3].plot(s.t, s.q_cmd, color=c, lw=1.0, label=f'position command, {_label(sc, v)}')
        ax[3].plot(s.t, s.q, color=c, lw=0.8, ls=':', label=f'link angle, {_label(sc, v)}')
    if np.any(np.isfinite(first.kv)):
        ax[2].plot(first.t, first.kv, color=TRUE, ls='--', lw=1.2, label='true stiffness')
    ax[3].plot(first.t, first.q_ref, color='tab:gray', lw=1.0, ls='--',
               label='free-motion reference')
    if first.tau_true is not None:
        qe = _surface(sc, first)
        if qe is not None:
            ax[3].plot(first.t, qe, color='tab:green', lw=1.0, ls='-.', label='surface qe')
    lo = min(np.nanmin(first.q_ref), np.nanmin(first.q))
    hi = max(np.nanmax(first.q_ref), np.nanmax(first.q))
    pad = max(1e-3, 0.15 * (hi - lo))
    ax[3].set_ylim(lo - pad, hi + pad)
    band = np.maximum(0.05 * np.abs(first.fd), 0.05)
    ax[1].fill_between(first.t, -band, band, color='tab:green', alpha=0.12,
                       label='settling band')
    ax[0].set_ylabel('force [Nm]')
    ax[0].set_title(_title(sc), fontsize=10)
    ax[1].set_ylabel('force error [Nm]')
    ax[2].set_ylabel('stiffness [N/m]')
    ax[2].set_yscale('log')
    ax[3].set_ylabel('angle [rad]')
    ax[3].set_xlabel('time [s]')
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc='best', fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _surface(sc: Scenario, s: Series) -> Optional[np.ndarray]:
    """The surface position qe(t) from the scenario (nan where there is no surface)."""
    env = sc.environment
    stiff = env['stiffness']
    if not isinstance(stiff, (int, float)) or stiff > 0:
        motion = env['surface_motion']
        qe = np.array([env['surface_position'] + (motion(t) if motion is not None else 0.0)
                       for t in s.t])
        gone = s.kv <= 0.0 if np.any(np.isfinite(s.kv)) else np.zeros(s.t.shape, bool)
        qe[gone & (s.force <= 0.0)] = math.nan
        return qe
    return None


def plot_still_overview(scenarios: Dict[str, Scenario], runs: Dict[str, Dict[str, Series]],
                        path: pathlib.Path) -> bool:
    """Figs. 13-14: the still surfaces, one panel per (Fd, stiffness); False when none ran."""
    names = [n for n in runs if n.startswith('still_')]
    if not names:
        return False
    surfaces = [s for s in ('soft', 'medium', 'stiff') if any(f'_{s}_' in n for n in names)]
    forces = sorted({n.rsplit('_', 1)[1] for n in names}, key=float)
    plt = _plt()
    fig, axes = plt.subplots(len(forces), len(surfaces), figsize=(4 * len(surfaces),
                                                                  2.8 * len(forces)),
                             squeeze=False, sharex=True)
    for i, fd in enumerate(forces):
        for j, surf in enumerate(surfaces):
            a = axes[i][j]
            name = f'still_{surf}_{fd}'
            if name not in runs:
                a.set_visible(False)
                continue
            sc = scenarios[name]
            for v in _order(sc, runs[name]):
                s = runs[name][v]
                a.plot(s.t, s.force, color=_color(sc, v), lw=1.0, label=_label(sc, v))
            a.plot(s.t, s.fd, color=TRUE, ls='--', lw=1.0, label='Fd')
            a.set_title(f'{surf} ({sc.environment["stiffness"]:g} N/m), Fd = {fd} Nm',
                        fontsize=9)
            a.grid(alpha=0.3)
            if j == 0:
                a.set_ylabel('force [Nm]')
            if i == len(forces) - 1:
                a.set_xlabel('time [s]')
            if i == 0 and j == 0:
                a.legend(fontsize=7, loc='lower right')
    fig.suptitle('Still surfaces (paper 5.2, Figs. 13-14): true contact force, '
                 'controller Kv x5 wrong')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def plot(sc: Scenario, runs: Dict[str, Series], path: pathlib.Path, threshold: float) -> None:
    """The figure of one scenario."""
    if sc.controller:
        plot_force(sc, runs, path)
    else:
        plot_observer(sc, runs, path, threshold)
