"""PNG plots of the runs, the paper's Figs. 5-7 and 13-16 redrawn from the bags (matplotlib Agg).

* observer scenario (Fig. 5): true vs estimated external torque of both observers with the
  collision threshold, a zoom on each onset (as many panels as onsets, none left empty), the
  estimation error, the contact flags;
* force scenarios (Figs. 6, 7, 13-16): desired vs actual (true) contact force, every variant
  overlaid; the force error, drawn only while tracking a real contact (onset and contact
  phases with a true force > 0; spans where the controller tracks with no true contact are
  shaded as false contacts); the true stiffness and our online estimate; the position command,
  the link angle, the reference and the surface;
* every figure marks the scenario's parameter changes (a vertical line each, labelled with
  what was set); ours is blue, the baseline orange, any other variant a colour of its own;
* ``still_overview.png`` (Figs. 13-14): the nine still surfaces side by side.
"""

from __future__ import annotations

import math
import pathlib
from typing import Dict, Optional

import numpy as np

from collab_joint_force.core.law.status import PHASE_NAMES
from collab_joint_force.scenarios.measures import Series
from collab_joint_force.scenarios.spec import Scenario

OURS, BASE, TRUE = 'tab:blue', 'tab:orange', 'black'
#: other variants (none of the colours used for truth, threshold, surface or markers)
OTHERS = ('tab:purple', 'tab:brown', 'tab:pink', 'tab:olive', 'tab:cyan', 'navy', 'maroon',
          'darkgoldenrod')
MARK = 'tab:gray'
#: the controller phases in which the force error is the tracking error
TRACKING = tuple(float(PHASE_NAMES.index(p)) for p in ('onset', 'contact'))


def _plt() -> object:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _label(sc: Scenario, variant: str) -> str:
    role = sc.role(variant)
    return f'{variant} ({role})' if role else variant


def _color(sc: Scenario, variant: str) -> str:
    """Ours blue, the baseline orange, every other variant its own colour (in name order)."""
    if variant == sc.ours:
        return OURS
    if variant == sc.baseline:
        return BASE
    others = sorted(v for v in sc.variants if v not in (sc.ours, sc.baseline))
    i = others.index(variant) if variant in others else len(others)
    return OTHERS[i % len(OTHERS)]


def _changes(sc: Scenario, axes: list) -> None:
    """A vertical line at each parameter change on every panel, labelled on the first."""
    for k, ch in enumerate(sc.changes):
        what = ', '.join(f'{p}={v:g}' if isinstance(v, float) else f'{p}={v}'
                         for p, v in ch.params.items())
        for a in axes:
            a.axvline(ch.time, color=MARK, ls='-', lw=0.9, alpha=0.7,
                      label='parameter change' if a is axes[0] and k == 0 else None)
        axes[0].annotate(f'{ch.node}: {what}', (ch.time, 1.0), xycoords=('data', 'axes fraction'),
                         xytext=(3, -3), textcoords='offset points', rotation=90, va='top',
                         fontsize=7, color=MARK)


def tracking_error(s: Series) -> np.ndarray:
    """ef = Fd - F where it is a tracking error (onset or contact phase, true force > 0), nan
    elsewhere: free motion, release, hold, and false contacts (tracking with no true force)."""
    return np.where(np.isin(s.phase, TRACKING) & (s.force > 0.0), s.ef, np.nan)


def false_contact(s: Series) -> np.ndarray:
    """Where the controller tracks (onset or contact phase) with no true contact force."""
    return np.isin(s.phase, TRACKING) & (s.force <= 0.0)


def _title(sc: Scenario) -> str:
    return f'{sc.name} ({sc.section})\n{sc.title}'


def _order(sc: Scenario, runs: Dict[str, Series]) -> list:
    """Baseline first, ours on top."""
    return sorted(runs, key=lambda v: (v == sc.ours, v))


def plot_observer(sc: Scenario, runs: Dict[str, Series], path: pathlib.Path,
                  threshold: float) -> None:
    """Fig. 5, saved to ``path`` (:func:`observer_figure`)."""
    plt = _plt()
    fig = observer_figure(sc, runs, threshold)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def observer_figure(sc: Scenario, runs: Dict[str, Series], threshold: float) -> object:
    """Fig. 5: estimated vs true torque with the threshold, a zoom on each onset (one panel
    per onset, two at most: no empty panel), the estimation error, the contact flags."""
    plt = _plt()
    any_run = next(iter(runs.values()))
    onsets = _onsets(any_run, threshold)
    fig = plt.figure(figsize=(10, 11 if onsets else 8.5))
    ratios = [3, 2.2, 2, 1] if onsets else [3, 2, 1]
    gs = fig.add_gridspec(len(ratios), 2, height_ratios=ratios)
    top = fig.add_subplot(gs[0, :])
    if len(onsets) == 1:
        zooms = [fig.add_subplot(gs[1, :])]
    else:
        zooms = [fig.add_subplot(gs[1, i]) for i in range(len(onsets))]
    row = 2 if onsets else 1
    err = fig.add_subplot(gs[row, :], sharex=top)
    flags = fig.add_subplot(gs[row + 1, :], sharex=top)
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
    for k, v in enumerate(_order(sc, runs)):
        s = runs[v]
        if s.tau_true is not None:
            err.plot(s.t, s.est - s.tau_true, color=_color(sc, v), lw=0.8, label=_label(sc, v))
        flags.step(s.t, s.flag.astype(float) * (1.0 if v == sc.ours else 0.9 - 0.05 * k),
                   where='post', color=_color(sc, v), label=_label(sc, v))
    for a, t0 in zip(zooms, onsets):
        a.set_xlim(t0 - 0.02, t0 + 0.12)
        a.set_ylim(-0.3, 3.4 if t0 < 2.5 else 1.2)
        a.set_title(f'zoom: onset at {t0:.3f} s', fontsize=9)
        a.set_xlabel('time [s]')
    top.set_ylabel('torque [Nm]')
    top.set_title(_title(sc), fontsize=10)
    if zooms:
        zooms[0].set_ylabel('torque [Nm]')
    err.set_ylabel('estimate - true [Nm]')
    flags.set_ylabel('contact flag')
    flags.set_yticks([0, 1])
    flags.set_xlabel('time [s]')
    _changes(sc, [top, err, flags])
    for a in [top, err, flags] + zooms:
        a.grid(alpha=0.3)
    for a in (top, err, flags):
        a.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    return fig


def _onsets(s: Series, threshold: float) -> list:
    """Times the true torque first crosses the threshold after being below it (two at most)."""
    if s.tau_true is None:
        return []
    above = np.abs(s.tau_true) >= threshold
    idx = np.nonzero(above[1:] & ~above[:-1])[0] + 1
    return [float(s.t[i]) for i in idx[:2]]


def plot_force(sc: Scenario, runs: Dict[str, Series], path: pathlib.Path) -> None:
    """Figs. 6, 7, 13-16, saved to ``path`` (:func:`force_figure`)."""
    plt = _plt()
    fig = force_figure(sc, runs)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def force_figure(sc: Scenario, runs: Dict[str, Series]) -> object:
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
        ax[1].plot(s.t, tracking_error(s), color=c, lw=0.9,
                   label=f'ef = Fd - F while tracking, {_label(sc, v)}')
        fake = false_contact(s)
        if fake.any():
            ax[1].fill_between(s.t, 0, 1, where=fake, transform=ax[1].get_xaxis_transform(),
                               color=c, alpha=0.12, step='post',
                               label=f'false contact (tracking, F = 0), {_label(sc, v)}')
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
    _changes(sc, list(ax))
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc='best', fontsize=7)
    fig.tight_layout()
    return fig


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
