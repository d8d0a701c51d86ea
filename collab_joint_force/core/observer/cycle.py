"""The observer's whole per-sample path, once, over plain arrays (no messages, no clock).

One joint-state sample ``(t, q, qd, tau)`` goes, in this order, through

1. :meth:`~.momentum.MomentumObserver.step` (paper eqs. 3-7): the estimate ``r`` and the
   per-joint contact flags, or 'held' / 'rejected' (then nothing below runs);
2. the identification beside it (:class:`~.payload.PayloadIdentifier`, optional): the sample
   and the any-joint contact flag; in continuous mode, every :data:`CONTINUOUS_PERIOD` s of
   stamps, the estimate worth applying (``ObserverSample.proposal``; applying it is the
   caller's: the node sets its parameters);
3. the free-motion noise floor (:class:`ResidualFloor`): the peak ``|r|`` while no flag is up;
4. the contact flag ``any(contact)`` and whether it differs from the last estimate's (the first
   estimate counts as a change);
5. :meth:`~.collision.CollisionDetector.update`: ``r`` against the controller's expectation,
   which :meth:`ObserverCycle.expect` hands in (``expected_torque`` of stamp ``t``, one cycle
   late). ``ObserverSample.expected`` is the expectation the detector held for ``t`` *before*
   this update (``CollisionDetector.expected_at(t)[0]``, zero when stale): the controller's,
   as a bag records it;
6. on more than one joint, :class:`~.localize.LinkLocalizer`: the link the collision in
   progress is on (``ObserverSample.link``).

The observer node (:mod:`collab_joint_force.nodes.observer`), the bag replay's observer stage
and the offline closed loop are adapters around this object: they decode, call
:meth:`ObserverCycle.sample` / :meth:`ObserverCycle.expect` and publish what it returns.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Deque, Optional

import numpy as np

from .collision import CollisionDetector, CollisionResult
from .localize import LinkLocalizer
from .momentum import MomentumObserver, STATUS_HELD, STATUS_REJECTED
from .payload import PayloadIdentifier
from .state import ObserverResult
from collab_joint_force.core.arrays import ArrayLike

#: the continuous identification proposes its estimate at most this often [s of stamps]
CONTINUOUS_PERIOD = 0.5
#: the free-motion noise floor: peak |estimate| without a flag over this many 1 s buckets
FLOOR_BUCKETS = 60


class ResidualFloor:
    """Peak ``|r|`` of the samples without a contact flag, per 1 s bucket of stamps, over the
    last ``buckets`` buckets (the node's ``free_residual_peak`` diagnostic)."""

    def __init__(self, buckets: int = FLOOR_BUCKETS) -> None:
        self._peaks: Deque[float] = deque(maxlen=buckets)
        self._bucket_end = -math.inf

    def add(self, stamp: float, r: np.ndarray) -> None:
        """One estimate of a sample without a flag."""
        peak = float(np.max(np.abs(r)))
        if stamp >= self._bucket_end or not self._peaks:
            self._peaks.append(peak)
            self._bucket_end = stamp + 1.0
        elif peak > self._peaks[-1]:
            self._peaks[-1] = peak

    @property
    def peak(self) -> float:
        """The largest bucket peak [Nm], NaN before the first sample."""
        return max(self._peaks) if self._peaks else math.nan

    def __len__(self) -> int:
        return len(self._peaks)


@dataclass(frozen=True)
class ObserverSample:
    """What one sample gave.

    ``status``, ``note``: the observer's ('ok', 'init', 'reset', 'held', 'rejected');
    ``r`` the estimate (n,) [Nm] (a copy), None when held or rejected (nothing to publish);
    ``contact`` any joint in contact (the last estimate's when held / rejected) and
    ``contact_changed`` whether that differs from the previous estimate's (False when held /
    rejected); ``expected`` the controller's expectation for ``t`` as the detector held it
    before this update (n,) [Nm], zero when stale; ``collision`` the detector's result, None
    when there was no estimate; ``result`` the observer's own :class:`~.state.ObserverResult`
    (per-joint flags, onsets, dt); ``proposal`` the continuous identification's values to
    apply (``PayloadIdentifier.names`` order) or None; ``link`` the link the collision in
    progress is on (1-based, :class:`~.localize.LinkLocalizer`; 0: none, or a single joint).
    """

    status: str
    note: str
    r: Optional[np.ndarray]
    contact: bool
    contact_changed: bool
    expected: np.ndarray
    collision: Optional[CollisionResult]
    result: ObserverResult
    proposal: Optional[np.ndarray] = None
    link: int = 0

    @property
    def estimated(self) -> bool:
        """True when the sample gave an estimate (status 'init', 'ok' or 'reset')."""
        return self.r is not None


class ObserverCycle:
    """The observer's per-sample path (module doc) around its three cores.

    ``observer``, ``collision``: the estimator and the collision detector (the same joint
    count); ``identifier``: the payload identification beside them, or None;
    ``continuous_period`` [s of stamps]: how often a continuous proposal is looked at.
    """

    def __init__(self, observer: MomentumObserver, collision: CollisionDetector,
                 identifier: Optional[PayloadIdentifier] = None,
                 continuous_period: float = CONTINUOUS_PERIOD) -> None:
        if collision.n != observer.n:
            raise ValueError(f'collision detector has {collision.n} joints, the observer '
                             f'{observer.n}')
        self.observer = observer
        self.collision = collision
        self.identifier = identifier
        self.continuous_period = float(continuous_period)
        self.floor = ResidualFloor()
        self._last_contact: Optional[bool] = None
        self._next_proposal = -math.inf
        # which link a collision is on: an arm's question (a single joint has one link)
        self.localizer = LinkLocalizer() if observer.n > 1 else None

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.observer.n

    @property
    def last_contact(self) -> Optional[bool]:
        """The any-joint flag of the last estimate (None before the first)."""
        return self._last_contact

    def expect(self, t: float, expected: ArrayLike) -> bool:
        """The controller's ``expected_torque`` (n,) [Nm] for the estimate of stamp ``t`` [s];
        False (ignored) when not finite, of the wrong length or older than the one held."""
        return self.collision.expect(t, np.asarray(expected, dtype=float))

    def sample(self, t: float, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> ObserverSample:
        """One joint-state sample (stamp ``t`` [s], link angle, velocity, joint torque (n,))."""
        res = self.observer.step(t, q, qd, tau)
        expected = self.collision.expected_at(t)[0].copy()
        if res.status in (STATUS_HELD, STATUS_REJECTED):
            return ObserverSample(res.status, res.note, None, bool(self._last_contact), False,
                                  expected, None, res)
        flag = bool(res.contact.any())
        proposal = self._identify(t, q, qd, tau, flag)
        if not flag:
            self.floor.add(t, res.r)
        changed = flag != self._last_contact
        self._last_contact = flag
        col = self.collision.update(t, res.r)
        link = (0 if self.localizer is None else
                self.localizer.update(t, bool(col.active.any()), col.residual))
        return ObserverSample(res.status, res.note, res.r.copy(), flag, changed, expected, col,
                              res, proposal, link)

    def _identify(self, t: float, q: ArrayLike, qd: ArrayLike, tau: ArrayLike,
                  flag: bool) -> Optional[np.ndarray]:
        """The identification's step; its continuous proposal when one is due."""
        ident = self.identifier
        if ident is None:
            return None
        ident.step(t, np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                   np.asarray(tau, dtype=float), flag)
        if ident.continuous and t >= self._next_proposal:
            self._next_proposal = t + self.continuous_period
            return ident.proposal()
        return None
