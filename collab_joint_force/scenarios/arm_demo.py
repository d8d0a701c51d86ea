"""The demo's arm scenarios (issue 26, item 5): the 7-joint arm pressing, tracking and being
touched, ours beside the constant-impedance baseline, offline (:mod:`.arm`), scored and
plotted.

Each scenario is a :func:`~collab_joint_force.scenarios.arm.press` of the simulated Panda with
the end-effector force law on a 10000 N/m plane 2 mm under the flange; both variants run on
identical inputs. The metrics (the single joint's names; forces in N at the flange):

* ``mean_abs_ef``: mean |F - Fd| from the first contact to the end;
* ``steady_ef``: the same from 1 s after the first contact;
* ``onset_overshoot``: max(F - Fd) in the first second of contact;
* ``contact_lost``: samples with F = 0 after the first contact;
* ``collision_delay`` and ``link``: on the scenarios with a hand on link 4, how long after the
  push's start the observer flagged a collision and which link it named by the collision's end
  (ours only);
* ``payload_mass`` and ``rms_after``: the payload scenario's identified mass and the estimate's
  worst joint RMS error after the identification.

Targets (the issue's): still plane ``steady_ef <= 0.2``, ``onset_overshoot <= 1``; ours'
``mean_abs_ef <= 0.5x`` the baseline's on the still and the moving plane; no contact lost;
the hand on link 4 named link 4 (flagged, the delay reported: the issue's 30 ms is for 5 N at
the flange, ``test/test_arm_collision.py``); the payload within 5 % and the RMS <= 0.1 Nm.
"""

from __future__ import annotations

import math
import pathlib
from typing import Any, Callable, Dict, List, Tuple

import numpy as np

BASELINE = {'law': 'constant', 'lag_comp': 'none', 'k_env_max': 10000.0,
            'collision_reaction': 'ignore'}
PUSH_T = 2.5        # s: the hand's push starts then, 0.3 s long, 15 N
MOVING = {'type': 'sine', 'amplitude': 0.002, 'freq_hz': 0.3, 'start': 2.0}


def _step_force(t: float) -> float:
    return 10.0 if t < 2.5 else (20.0 if t < 4.0 else 5.0)


def _sine_force(t: float) -> float:
    return 10.0 + 3.0 * math.sin(2.0 * math.pi * 0.5 * t)


def _push() -> Any:
    from collab_joint_force.arm.plant import LinkPush
    return LinkPush('panda_link4', (0.0, 0.2, 0.06), (15.0, 0.0, -5.0), PUSH_T, 0.3)


def _free_reference(t: float) -> float:
    return 0.02 * math.sin(2.0 * math.pi * 0.5 * t)      # the flange moving +-5 mm


#: name -> (title, duration [s], desired force, press keyword arguments, compare baseline)
SCENARIOS: Dict[str, Tuple[str, float, Callable[[float], float], Dict[str, Any], bool]] = {
    'arm_still': ('press 10 N on a still plane', 3.0, lambda t: 10.0, {}, True),
    'arm_moving': ('press 10 N, the plane moving 2 mm at 0.3 Hz', 6.0, lambda t: 10.0,
                   {'motion': MOVING}, True),
    'arm_force_step': ('Fd 10 -> 20 -> 5 N', 5.5, _step_force, {}, True),
    'arm_force_sine': ('Fd 10 + 3 sin(2 pi 0.5 t) N', 5.0, _sine_force, {}, True),
    'arm_hand_press': ('a 15 N hand on link 4 while pressing 10 N', 3.5, lambda t: 10.0,
                       {'pushes': 'link4'}, False),
    'arm_hand_free': ('a 15 N hand on link 4 in free motion', 3.5, lambda t: 0.0,
                      {'pushes': 'link4', 'stiffness': 0.0, 'reference': _free_reference},
                      False),
}


def _metrics(r: Any, pushed: bool) -> Dict[str, float]:
    tc = r.contact_start()
    out: Dict[str, float] = {}
    if math.isfinite(tc):
        c = r.t >= tc
        err = np.abs(r.force - r.desired)
        out['mean_abs_ef'] = float(err[c].mean())
        out['steady_ef'] = float(err[r.t > tc + 1.0].mean())
        first = c & (r.t < tc + 1.0)
        out['onset_overshoot'] = float(np.max(r.force[first] - r.desired[first]))
        out['contact_lost'] = float(np.sum(r.force[c] <= 0.0))
    if pushed:
        during = (r.t >= PUSH_T) & (np.nan_to_num(r.collision) > 0.5)
        hit = np.nonzero(during)[0]
        out['collision_delay'] = float(r.t[hit[0]] - PUSH_T) if hit.size else math.inf
        out['link'] = float(np.nanmax(r.link[during])) if hit.size else 0.0
    return out


def run_one(item: Tuple[str, str]) -> Tuple[str, str, Dict[str, float], Dict[str, list]]:
    """One variant of one scenario (also in a worker process)."""
    from collab_joint_force.scenarios.arm import press
    name, variant = item
    _title, duration, fd, kwargs, _ = SCENARIOS[name]
    kwargs = dict(kwargs)
    pushed = kwargs.pop('pushes', None) is not None
    r = press(duration, fd, law=BASELINE if variant == 'baseline' else None,
              pushes=[_push()] if pushed else (), **kwargs)
    series = {'t': r.t.tolist(), 'force': r.force.tolist(), 'desired': r.desired.tolist()}
    return name, variant, _metrics(r, pushed), series


def run_payload() -> Dict[str, float]:
    """The unannounced 1 kg payload, then the identification
    (:func:`~collab_joint_force.scenarios.arm.payload_experiment`)."""
    from collab_joint_force.scenarios.arm import payload_experiment
    run = payload_experiment(4.0)
    p, after = run.payload, run.after
    return {'payload_mass': p.mass if p is not None else math.nan,
            'rms_before': float(run.before.max()),
            'rms_after': float(after.max()) if after is not None else math.nan}


def targets(results: Dict[str, Dict[str, Dict[str, float]]]) -> List[Tuple[str, bool, str]]:
    """(target, met, figure) of the module docstring's targets."""
    out = []
    still = results['arm_still']['ours']
    out.append(('still: steady mean abs ef <= 0.2 N', still['steady_ef'] <= 0.2,
                f"{still['steady_ef']:.3f} N"))
    out.append(('still: onset overshoot <= 1 N', still['onset_overshoot'] <= 1.0,
                f"{still['onset_overshoot']:.2f} N"))
    for name, key in (('arm_still', 'steady_ef'), ('arm_moving', 'mean_abs_ef')):
        o, b = results[name]['ours'], results[name]['baseline']
        ratio = o[key] / b[key]
        out.append((f'{name}: ours <= 0.5x the baseline ({key})', ratio <= 0.5,
                    f'{ratio:.2f}x'))
    # the hand while pressing is a collision: the reaction (soften, the default) takes the
    # pressing force off on purpose
    lost = sum(r['ours'].get('contact_lost', 0.0) for n, r in results.items()
               if n not in ('arm_hand_free', 'arm_hand_press', 'arm_payload'))
    out.append(('no contact lost (ours; the hand scenarios aside)', lost == 0,
                f'{lost:.0f} samples'))
    for name in ('arm_hand_press', 'arm_hand_free'):
        o = results[name]['ours']
        out.append((f'{name}: flagged', math.isfinite(o['collision_delay']),
                    f"after {1e3 * o['collision_delay']:.0f} ms"))
        out.append((f'{name}: names link 4', o['link'] == 4.0, f"link {o['link']:.0f}"))
    p = results['arm_payload']['ours']
    out.append(('payload within 5 %', abs(p['payload_mass'] - 1.0) <= 0.05,
                f"{p['payload_mass']:.3f} kg"))
    out.append(('estimate RMS after identify <= 0.1 Nm', p['rms_after'] <= 0.1,
                f"{p['rms_after']:.3f} Nm (before {p['rms_before']:.2f})"))
    return out


def plot(name: str, runs: Dict[str, Dict[str, list]], png: pathlib.Path) -> None:
    """The scenario's force against the desired one, ours and the baseline."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for variant, s in runs.items():
        ax.plot(s['t'], s['force'], label=f'{variant}: F', lw=1.0)
    first = next(iter(runs.values()))
    ax.plot(first['t'], first['desired'], 'k--', lw=0.8, label='Fd')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('normal force [N]')
    ax.set_title(f'{name}: {SCENARIOS[name][0]}')
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def run(out: pathlib.Path, mapper: Callable[[Callable, list], list],
        draw: bool = True) -> str:
    """Every arm scenario (``mapper``: the demo's worker pool's ``map``), the plots, ``arm.json``
    and an "Arm" section appended to ``report.md``; returns the terminal table."""
    import json
    items = [(n, v) for n, spec in SCENARIOS.items()
             for v in (('ours', 'baseline') if spec[4] else ('ours',))]
    done = mapper(run_one, items)
    results: Dict[str, Dict[str, Dict[str, float]]] = {n: {} for n in SCENARIOS}
    series: Dict[str, Dict[str, Dict[str, list]]] = {n: {} for n in SCENARIOS}
    for name, variant, metrics, s in done:
        results[name][variant], series[name][variant] = metrics, s
    results['arm_payload'] = {'ours': run_payload()}
    pngs = []
    if draw:
        for name in SCENARIOS:
            png = out / f'{name}.png'
            plot(name, series[name], png)
            pngs.append(png.name)
    checks = targets(results)
    (out / 'arm.json').write_text(json.dumps(
        {'results': results, 'targets': [{'target': t, 'met': m, 'value': v}
                                         for t, m, v in checks]}, indent=1, default=str))
    lines = ['| arm scenario | ours mean abs ef [N] | baseline | ours steady [N] | '
             'overshoot [N] | collision |', '|---|---|---|---|---|---|']
    for name in SCENARIOS:
        o, b = results[name]['ours'], results[name].get('baseline', {})

        def f(d: Dict[str, float], k: str) -> str:
            return f'{d[k]:.3f}' if k in d and math.isfinite(d[k]) else '-'
        col = (f"{1e3 * o['collision_delay']:.0f} ms, link {o['link']:.0f}"
               if 'link' in o and math.isfinite(o['collision_delay']) else '-')
        lines.append(f'| {name} | {f(o, "mean_abs_ef")} | {f(b, "mean_abs_ef")} | '
                     f'{f(o, "steady_ef")} | {f(o, "onset_overshoot")} | {col} |')
    lines += ['', '| arm target | met | value |', '|---|---|---|']
    lines += [f'| {t} | {"PASS" if m else "FAIL"} | {v} |' for t, m, v in checks]
    table = '\n'.join(lines)
    with open(out / 'report.md', 'a', encoding='utf-8') as fh:
        fh.write('\n## The 7-joint arm (offline: scenarios/arm_demo.py)\n\n' + table + '\n')
        fh.write(''.join(f'\n![{p}]({p})\n' for p in pngs))
    return table
