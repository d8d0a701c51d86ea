"""What a :class:`~.momentum.MomentumObserver` carries from one sample to the next.

The observer's explicit state interface: ``obs.state()`` exports an :class:`ObserverState`
(copies), ``obs.last`` the last :class:`ObserverResult`, and ``obs.load_state(state, last)``
puts both back, so that the next ``step`` continues exactly as it would have (a checkpoint,
or a second observer continuing the first); nothing else of the observer's is written from
outside. Configuration (gains, friction, bias, contact thresholds)
is not state: it comes from the observer's parameters.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

#: The statuses a step reports (:attr:`ObserverResult.status`).
STATUSES = ('init', 'ok', 'reset', 'held', 'rejected')


class ObserverResult(NamedTuple):
    """One step's output. ``status``: 'init' | 'ok' | 'held' | 'reset' | 'rejected'."""

    stamp: float
    r: np.ndarray          # external torque estimate (n,) [Nm], bias removed
    contact: np.ndarray    # (n,) bool
    onset: np.ndarray      # (n,) onset stamp of the current contact [s], NaN when none
    status: str
    dt: float
    note: str = ''


class ObserverState(NamedTuple):
    """The observer's state (n joints), everything ``step`` reads besides its inputs.

    ``stamp`` [s] the last accepted stamp (None before the first); ``e = p - p_hat`` and
    ``r_raw`` (the second-order state of eq. 5, ``r_raw`` before the bias is removed);
    ``bias`` the re-zeroing bias; ``p_prev``, ``u_prev`` the momentum and known torque of the
    last accepted sample (the interval ends of ``d_k``); ``d_last`` the last interval's
    ``d_k`` (first order's ``r'``); the contact detector's ``contact`` flags and the stamps
    its pending (``first_above``) and releasing (``first_below``) events started at, NaN when
    none (:mod:`.contact`).
    """

    stamp: Optional[float]
    e: np.ndarray
    r_raw: np.ndarray
    bias: np.ndarray
    p_prev: np.ndarray
    u_prev: np.ndarray
    d_last: np.ndarray
    contact: np.ndarray
    first_above: np.ndarray
    first_below: np.ndarray
