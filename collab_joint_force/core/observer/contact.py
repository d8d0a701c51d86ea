"""Per-joint collision / contact detection on the external-torque estimate.

The paper (Sect. 4.1 and 5.1) flags a contact when the observed external torque exceeds a small
threshold ``F_t = 0.3 Nm`` (0.2 Nm for the human-hand experiment). A bare threshold chatters on
noise, so here, per joint ``i`` and with ``a_i = |r_i|``:

* *pending*: ``a_i > threshold_i`` starts a candidate event at the first stamp above it (the
  onset); falling back to ``a_i <= threshold_i`` before confirmation cancels it;
* *contact*: the candidate is confirmed once ``a_i`` has stayed above the threshold for
  ``stamp - onset >= min_duration`` (so a single-sample spike never flags when
  ``min_duration > dt``; ``min_duration = 0`` flags on the first sample above);
* *release* (hysteresis): a contact ends once ``a_i < release_ratio * threshold_i`` has held for
  ``release_duration``; the onset stays the stamp of the first crossing until then.

Everything is vectorized over joints (no Python loop per joint). No clock is read: stamps are
the caller's.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Tuple

import numpy as np

from collab_joint_force.core.arrays import ArrayLike

_EPS_T = 1e-9  # stamp comparison slack [s] (float stamps from sec + nanosec)


@dataclass(frozen=True)
class ContactParams:
    """Detector parameters (scalars or per-joint sequences).

    ``threshold`` [Nm]: paper's F_t = 0.3 Nm. ``release_ratio`` (0, 1]: release below this
    fraction of the threshold. ``min_duration`` [s]: time above threshold before a contact is
    confirmed (default 4 ms = 3 samples at 2 ms, 5 at 1 ms). ``release_duration`` [s]: time
    below the release level before release.
    """

    threshold: ArrayLike = 0.3
    release_ratio: float = 0.5
    min_duration: float = 0.004
    release_duration: float = 0.0


def check_contact_params(params: ContactParams) -> list[str]:
    """Human-readable reasons why ``params`` are unusable (empty when fine)."""
    reasons = []
    thr = np.asarray(params.threshold, dtype=float)
    if not np.all(np.isfinite(thr)) or np.any(thr <= 0.0):
        reasons.append(f'collision_threshold must be finite and > 0 Nm, got {params.threshold}')
    rr = float(params.release_ratio)
    if not (math.isfinite(rr) and 0.0 < rr <= 1.0):
        reasons.append(f'release_ratio must be in (0, 1], got {params.release_ratio}')
    for name in ('min_duration', 'release_duration'):
        v = float(getattr(params, name))
        if not (math.isfinite(v) and v >= 0.0):
            reasons.append(f'{name} must be finite and >= 0 s, got {v}')
    return reasons


class ContactLimits(NamedTuple):
    """The detector's rules as :meth:`ContactDetector.update` applies them, per joint.

    ``threshold`` and ``release`` (n,) [Nm]; ``min_duration`` and ``release_duration`` [s]
    less the stamp comparison slack.
    """

    threshold: np.ndarray
    release: np.ndarray
    min_duration: float
    release_duration: float


#: The detector's state: ``(contact, first_above, first_below)``, (n,) each: the flags and the
#: stamps the pending and the releasing events started at (NaN when none).
ContactEvents = Tuple[np.ndarray, np.ndarray, np.ndarray]


class ContactDetector:
    """Threshold + hysteresis + minimum-duration contact flags, one per joint.

    State interface: :meth:`events` exports the state (copies), :meth:`load_events` puts it
    back; :attr:`limits` are the rules in the form :meth:`update` applies them.
    """

    def __init__(self, n: int, params: ContactParams = ContactParams()) -> None:
        self.n = int(n)
        self.set_params(params)
        self.reset()

    def set_params(self, params: ContactParams) -> None:
        """Swap in new thresholds and durations, keeping the current contact state.

        Raises ValueError (the :func:`check_contact_params` reasons) and changes nothing when
        ``params`` are unusable.
        """
        reasons = check_contact_params(params)
        if reasons:
            raise ValueError('; '.join(reasons))
        self.params = params
        self._thr = np.broadcast_to(np.asarray(params.threshold, dtype=float), (self.n,)).copy()
        self._release = self._thr * float(params.release_ratio)
        self._min_dur = float(params.min_duration) - _EPS_T
        self._rel_dur = float(params.release_duration) - _EPS_T

    def reset(self) -> None:
        """Forget all events: no contact, no pending onset."""
        self._contact = np.zeros(self.n, dtype=bool)
        self._first_above = np.full(self.n, np.nan)
        self._first_below = np.full(self.n, np.nan)
        self._idle = True   # no contact and nothing pending anywhere (fast path)

    @property
    def limits(self) -> ContactLimits:
        """Thresholds and durations as :meth:`update` compares them."""
        return ContactLimits(self._thr, self._release, self._min_dur, self._rel_dur)

    def events(self) -> ContactEvents:
        """Copy of the state: ``(contact, first_above, first_below)``."""
        return self._contact.copy(), self._first_above.copy(), self._first_below.copy()

    def load_events(self, contact: np.ndarray, first_above: np.ndarray,
                    first_below: np.ndarray) -> None:
        """Put back a state :meth:`events` exported (or one the same updates would leave)."""
        self._contact = np.array(contact, dtype=bool).reshape(self.n)
        self._first_above = np.array(first_above, dtype=float).reshape(self.n)
        self._first_below = np.array(first_below, dtype=float).reshape(self.n)
        self._idle = not self.busy.any()

    @property
    def contact(self) -> np.ndarray:
        """Confirmed contact flags, shape (n,) bool (copy)."""
        return self._contact.copy()

    @property
    def onset(self) -> np.ndarray:
        """Onset stamp of the current contact per joint [s], NaN when none (copy)."""
        return np.where(self._contact, self._first_above, np.nan)

    @property
    def pending(self) -> np.ndarray:
        """Joints above threshold but not yet confirmed (copy)."""
        return ~self._contact & ~np.isnan(self._first_above)

    @property
    def busy(self) -> np.ndarray:
        """Contact or pending: joints whose estimate must not be absorbed into a bias."""
        return self._contact | ~np.isnan(self._first_above)

    def update(self, stamp: float, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feed the estimate ``r`` (n,) at ``stamp`` [s]; return ``(contact, onset)`` copies.

        Non-finite entries of ``r`` leave that joint's state unchanged.
        """
        a = np.abs(np.asarray(r, dtype=float))
        above = a > self._thr               # False for NaN
        if self._idle and not above.any():
            return np.zeros(self.n, dtype=bool), np.full(self.n, np.nan)
        valid = np.isfinite(a)
        c = self._contact
        below_thr = valid & ~above
        # pending events: start at the first stamp above, cancel when back below the threshold
        start = above & ~c & np.isnan(self._first_above)
        self._first_above[start] = stamp
        self._first_above[below_thr & ~c] = np.nan
        confirm = above & ~c & (stamp - self._first_above >= self._min_dur)
        # release with hysteresis
        low = valid & c & (a < self._release)
        self._first_below[valid & c & ~low] = np.nan
        self._first_below[low & np.isnan(self._first_below)] = stamp
        release = low & (stamp - self._first_below >= self._rel_dur)
        c |= confirm
        c &= ~release
        self._first_above[release] = np.nan
        self._first_below[release] = np.nan
        self._idle = not self.busy.any()
        return self.contact, self.onset
