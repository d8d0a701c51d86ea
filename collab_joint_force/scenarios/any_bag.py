"""The metrics of any recorded run, with no ``/scenario`` message: what a real joint's bag holds.

:func:`score_run` computes, on the :class:`~collab_joint_force.scenarios.measures.Series` of a
bag (:mod:`.score` reads it), every metric the recorded topics allow, and for each one it
cannot compute the reason (the topic that was not recorded, or no sample where it applies).
``F`` is the contact force (the simulator's ground truth, else ``max(0, -side tau_hat)``);
``dt_i = t_{i+1} - t_i`` weighs the time integrals (the last sample gets the median period).

=========================  ==============================================================
metric                     definition
=========================  ==============================================================
duration_s                 ``t_N - t_0`` of the joint-state (or ground-truth) stamps
input_gaps                 ``/joint_states`` stamp intervals longer than 3x their median
longest_input_gap_s        the longest such interval [s]
estimate_gaps              the same for ``/external_torque`` (the observer's output)
contacts                   contact onsets: rising edges of ``/contact`` (else ``F > threshold``)
contact_s                  time in contact, ``sum dt_i`` over the contact samples [s]
longest_contact_s          the longest contact [s]
peak_force                 ``max F`` [Nm]
above_force_max_s          ``sum dt_i`` over ``F > force_max`` [s] (force_max: the
                           controller's default unless given)
mean_abs_ef, rms_ef,       ``|Fd - F|`` over the samples in contact with a desired force
max_abs_ef                 ``Fd > 0`` recorded (``/desired_force``) [Nm]
collisions                 rising edges of the observer's ``/collision`` flag
reactions                  times the controller's collision state left ``normal`` (status)
free_noise_std             std of ``tau_hat`` (of ``tau_hat - tau`` with ground truth) over
                           free motion: not in contact, and 0.2 s away from any contact [Nm]
=========================  ==============================================================
"""

from __future__ import annotations

import math
from typing import Dict, Mapping, Tuple

import numpy as np

from collab_joint_force.scenarios.measures import Series

#: samples this close [s] to a contact are not free motion (the estimate's transients)
FREE_MARGIN = 0.2
#: fewer free-motion samples than this: no noise figure
MIN_FREE = 50
#: an input interval longer than this many median periods is a gap
GAP_FACTOR = 3.0


def _dt(t: np.ndarray) -> np.ndarray:
    if len(t) < 2:
        return np.zeros(len(t))
    d = np.diff(t)
    return np.append(d, np.median(d))


def _runs(mask: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(start, end) indices (end exclusive) of the runs of True in ``mask``."""
    m = np.concatenate(([False], mask.astype(bool), [False])).astype(int)
    d = np.diff(m)
    return np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]


def _gaps(stamps: np.ndarray) -> Tuple[float, float]:
    """(intervals longer than GAP_FACTOR x the median, the longest interval [s])."""
    d = np.diff(np.sort(stamps))
    if not len(d):
        return math.nan, math.nan
    return float(np.count_nonzero(d > GAP_FACTOR * np.median(d))), float(d.max())


def _near(t: np.ndarray, mask: np.ndarray, margin: float) -> np.ndarray:
    """Samples within ``margin`` [s] of a True sample of ``mask``."""
    hits = t[mask]
    if not len(hits):
        return np.zeros(len(t), dtype=bool)
    i = np.clip(np.searchsorted(hits, t), 1, len(hits)) - 1
    j = np.clip(i + 1, 0, len(hits) - 1)
    return (np.abs(t - hits[i]) <= margin) | (np.abs(t - hits[j]) <= margin)


def score_run(s: Series, recorded: Mapping[str, bool], stamps: Mapping[str, np.ndarray],
              force_max: float, threshold: float) -> Tuple[Dict[str, float], Dict[str, str]]:
    """(metrics, {metric: why it was not computed}) of a run (module docstring).

    ``recorded`` says which inputs the bag holds (keys ``desired_force``, ``contact``,
    ``collision``, ``status``, ``estimate``); ``stamps`` the ``joint_states`` and
    ``external_torque`` stamps [s] for the gaps."""
    out: Dict[str, float] = {}
    why: Dict[str, str] = {}
    t, dt = s.t, _dt(s.t)
    out['duration_s'] = float(t[-1] - t[0]) if len(t) else math.nan
    for name, key, topic in (('input', 'joint_states', '/joint_states'),
                             ('estimate', 'external_torque', '/external_torque')):
        st = np.asarray(stamps.get(key, ()), dtype=float)
        if len(st) < 2:
            why[f'{name}_gaps'] = f'{topic} not recorded (fewer than 2 messages)'
            continue
        out[f'{name}_gaps'], longest = _gaps(st)
        if name == 'input':
            out['longest_input_gap_s'] = longest
    if not recorded.get('contact') and s.force_source == 'estimate' \
            and not recorded.get('estimate'):
        why['contacts'] = 'neither /contact nor /external_torque recorded: no contact known'
        in_contact = np.zeros(len(t), dtype=bool)
    else:
        in_contact = s.flag if recorded.get('contact') else s.force > threshold
        starts, ends = _runs(in_contact)
        lengths = [float(np.sum(dt[a:b])) for a, b in zip(starts, ends)]
        out['contacts'] = float(len(starts))
        out['contact_s'] = float(np.sum(dt[in_contact]))
        out['longest_contact_s'] = max(lengths) if lengths else 0.0
    finite = np.isfinite(s.force)
    if recorded.get('estimate') or s.force_source == 'truth':
        out['peak_force'] = float(np.max(s.force[finite])) if np.any(finite) else math.nan
        out['above_force_max_s'] = float(np.sum(dt[finite & (s.force > force_max)]))
    else:
        why['peak_force'] = why['above_force_max_s'] = \
            'no force: neither ground truth nor /external_torque recorded'
    _force_error(s, recorded, in_contact, out, why)
    if recorded.get('collision') and s.collision is not None:
        on = s.collision.astype(bool)
        out['collisions'] = float(np.count_nonzero(on & ~np.concatenate(([False], on[:-1]))))
    elif recorded.get('collision'):
        out['collisions'] = 0.0      # recorded, and never sent: the observer flagged none
    else:
        why['collisions'] = '/collision not recorded (the observer publishes it)'
    if recorded.get('status') and s.reaction is not None and np.any(np.isfinite(s.reaction)):
        off = np.nan_to_num(s.reaction) > 0.5
        out['reactions'] = float(np.count_nonzero(off & ~np.concatenate(([False], off[:-1]))))
    else:
        why['reactions'] = '/impedance_controller/status not recorded (or without collision)'
    _free_noise(s, recorded, in_contact, out, why)
    return out, why


def _force_error(s: Series, recorded: Mapping[str, bool], in_contact: np.ndarray,
                 out: Dict[str, float], why: Dict[str, str]) -> None:
    names = ('mean_abs_ef', 'rms_ef', 'max_abs_ef')
    if not recorded.get('desired_force'):
        reason = '/desired_force not recorded: no force error'
    elif not recorded.get('estimate') and s.force_source != 'truth':
        reason = 'no force: neither ground truth nor /external_torque recorded'
    else:
        sel = in_contact & (s.fd > 0.0) & np.isfinite(s.force)
        if np.any(sel):
            ef = np.abs(s.fd[sel] - s.force[sel])
            w = _dt(s.t)[sel]
            out['mean_abs_ef'] = float(np.sum(w * ef) / np.sum(w)) if np.sum(w) > 0 \
                else float(np.mean(ef))
            out['rms_ef'] = float(math.sqrt(np.mean(ef ** 2)))
            out['max_abs_ef'] = float(np.max(ef))
            return
        reason = 'no sample in contact with a desired force above 0'
    for n in names:
        why[n] = reason


def _free_noise(s: Series, recorded: Mapping[str, bool], in_contact: np.ndarray,
                out: Dict[str, float], why: Dict[str, str]) -> None:
    if not recorded.get('estimate'):
        why['free_noise_std'] = '/external_torque not recorded'
        return
    free = ~_near(s.t, in_contact, FREE_MARGIN) & np.isfinite(s.est)
    x = s.est - s.tau_true if s.tau_true is not None else s.est
    free &= np.isfinite(x)
    if np.count_nonzero(free) < MIN_FREE:
        why['free_noise_std'] = (f'fewer than {MIN_FREE} samples of free motion '
                                 f'({FREE_MARGIN:g} s away from contact)')
        return
    out['free_noise_std'] = float(np.std(x[free]))
