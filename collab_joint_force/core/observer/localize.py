"""Which link a collision is on, from the joints' residuals (issue 26, item 4).

A force ``f`` at a point ``p`` of link ``i`` of a serial arm acts on the joints as
``tau = J_p(q)^T f``, and the point's Jacobian has no column beyond joint ``i``: the links
after it do not move the point. So the collision's share of the residual (the estimate less
what the controller expects, :mod:`.collision`), taken as its change since before the
collision, ``D = Delta(t) - Delta(t_flag - LOOKBACK)`` (from a little before the collision is
flagged, so that the force's early rise is in it; the change removes a slow model error: a
payload, an identified mass off by a few percent), is zero on every joint ``j > i``. The link
is the last joint where it is not:

    i* = max { j : |D_j| > max(floor, ratio max_k |D_k|) }         (-1: none)

with ``floor`` a few times the residual's noise (0.03 Nm against the simulated arm's 0.002 Nm
standard deviation) and ``ratio`` (1 %) keeping a large collision's own transient on the
joints beyond it from counting. The threshold that *detects* a collision
(``collision_threshold``) is not the one that localizes it: a push on link 7 turns joint 7
(whose axis runs along the link) only by its tangential part times the link's radius, often
well under 0.2 Nm while joints 1-4 see several Nm. What the rule cannot see is a force with no
torque at all about joint ``i`` (through or along its axis): it then names the link before.
In motion the residual's increment also carries what the model misses of the motion (the
transmission's damping, friction): the rule is taken over the collision's first ``WINDOW``
(40 ms), the furthest link named in it.
:class:`LinkLocalizer` applies it to the collision detector's results as they come (the
observer's cycle, so the node publishes the link with the collision).
``test/test_arm_collision.py`` measures the share named right over random pushes. Pure numpy,
any number of joints.
"""

from __future__ import annotations

from collections import deque
from typing import Deque, Optional, Tuple

import numpy as np

from collab_joint_force.core.arrays import ArrayLike

FLOOR = 0.03    # Nm
RATIO = 0.01
#: the rule is applied over the collision's first this [s] (the observer's step response has
#: reached ~70 % by then at Ka = 2000, counted from the push; later the arm's own motion, and
#: the reaction's (``soften`` stopping a free motion), move the residual too: at 60 ms the
#: demo's hand on link 4 in free motion was named link 6 once the reaction was on)
WINDOW = 0.04
#: the baseline residual is taken this long [s] before the collision's first flagged update
#: (:class:`LinkLocalizer`)
LOOKBACK = 0.04


def colliding_link(increment: ArrayLike, floor: float = FLOOR, ratio: float = RATIO) -> int:
    """The 0-based index of the link (= of its joint) a collision's residual increment
    ``increment`` (n,) [Nm] puts it on, or -1 when no joint's exceeds the floor (module
    docstring)."""
    d = np.abs(np.asarray(increment, dtype=float))
    if not d.size:
        return -1
    beyond = np.nonzero(d > max(floor, ratio * float(d.max())))[0]
    return int(beyond[-1]) if beyond.size else -1


class LinkLocalizer:
    """The link of the collision in progress from the detector's updates (module docstring).
    The baseline is the residual ``lookback`` [s of stamps] before the collision's first
    flagged update: the flag comes 15-60 ms after the force begins (the observer's lag, the
    threshold, ``min_duration``), and the residual just before it already holds the force's
    early rise, most of it on the joints nearest the base, which the increment would then
    miss (measured over 91 flagged random pushes on the simulated Panda: 83 named right with
    the residual just before the flag, 89 with the one 40 ms before). While any joint is
    active, the furthest link :func:`colliding_link` names from the increment over the
    collision's first ``window`` [s] is the link (1-based; 0: no collision, or none above the
    floor yet)."""

    def __init__(self, window: float = WINDOW, lookback: float = LOOKBACK,
                 floor: float = FLOOR, ratio: float = RATIO) -> None:
        self.window, self.lookback = float(window), float(lookback)
        self.floor, self.ratio = float(floor), float(ratio)
        self._quiet: Deque[Tuple[float, np.ndarray]] = deque()
        self._base: Optional[np.ndarray] = None
        self._since: Optional[float] = None
        self.link = 0

    def update(self, t: float, active: bool, residual: ArrayLike) -> int:
        """One detector update at stamp ``t`` [s]: ``active`` any joint flagged, ``residual``
        (n,) [Nm]; returns :attr:`link`."""
        r = np.asarray(residual, dtype=float)
        if not active:
            q = self._quiet
            q.append((t, r.copy()))
            while len(q) > 1 and q[1][0] <= t - self.lookback + 1e-9:
                q.popleft()   # the oldest kept is the newest at least lookback old
            self._since, self.link = None, 0
            return 0
        if self._since is None:
            self._since = t
            self._base = self._quiet[0][1] if self._quiet else np.zeros_like(r)
        if t - self._since < self.window - 1e-9:
            self.link = max(self.link,
                            colliding_link(r - self._base, self.floor, self.ratio) + 1)
        return self.link
