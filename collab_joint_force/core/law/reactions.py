"""Graded reactions to a collision, and the hard limits that stop regardless (issue 16).

Pure numpy, no clock: the caller passes ``dt`` and the state it has.  A collision is the
observer side's residual (estimate minus the controller's expectation) above its threshold;
it enters through :meth:`Reactions.collision`.  States (``STATES``): ``normal`` -> ``reacting``
-> ``collided``; ``collision_reaction`` (``REACTIONS``) says what a new collision (a rising edge
of any joint's active flag in ``normal``) does:

* ``ignore``: logged and counted only; the state stays ``normal``.
* ``hold``: the command freezes where it is (``q_cmd(k) = q_cmd(k0)``) -> ``collided``.
* ``soften``: the force the controller was tracking, ``F0 = Fd_eff`` per joint in onset or
  contact (0 elsewhere), is ramped to zero over ``soften_time`` through the stiffness estimate
  ``k_hat`` [Nm/rad], keeping contact: with the surface at ``q_e = q0 - s F0 / k_hat``
  (``q0`` the command at the collision, ``s`` the surface side),

      q_cmd(t) = q0 + (q_e - q0) min(1, t / soften_time),   F = k (q - q_e) -> F0 (1 - t/T)

  open loop in position, since the measured force holds the push as well as the surface's
  reaction (tracking it to zero would leave the surface, or press it by the push); at
  ``t = soften_time`` it holds at ``q_e`` -> ``collided``.  It ends touching the surface up
  to the estimate's error: ``F0 (1/k_hat - 1/k)`` away from it (in, a residual force; out,
  just clear of it).
* ``retract``: the command backs away from the surface, ``q_goal = q0 - s retract_distance``,
  at ``retract_speed`` (``q_cmd += -s min(retract_speed dt, remaining)``), then holds ->
  ``collided``.
* soften and retract take force off: their command never moves toward the surface from the
  last command sent (``s (q_cmd(k) - q_cmd(k-1)) <= 0``), so a hold on stale input or the
  safety stage that backed the joint off in between is not undone when the ramp resumes.
* ``stop_and_resume`` (the paper's 5.1): the law keeps running with the desired force capped
  at ``stop_force`` and the free-motion reference frozen at the command of the collision
  (stop, hold the obstacle with a small force), yielding to a standing push by at most
  ``retract_distance`` away from the surface (``s (q0 - q_cmd) <= retract_distance``: the law
  would follow a push for ever); once no joint's collision is active and every joint is back
  in free motion (the obstacle has left: contact released) -> ``normal`` with the live
  reference again.

Hard limits, checked every cycle in every state but an earlier hard stop: a measured force
``|tau_ext_hat| > force_max`` or, in onset or contact, a link speed ``|q'| > contact_speed_max``
-> ``collided`` whatever the reaction (``taken`` = ``force_limit`` / ``speed_limit``); the
command holds, backing away from the surface at ``retract_speed`` while the force is above
``force_max``.  Defaults and their ISO/TS 15066 justification: README, "Collisions".

Every command a reaction makes goes through the controller's envelope (``clamp_output``:
``min(step_max, v_max dt)`` per cycle and ``[q_min, q_max]``; the caller does it, see
``ImpedanceController.command``).  After ``hold``, ``soften``, ``retract`` and a hard stop the
state stays ``collided`` until :meth:`reset` (the node's ``~/reset``), which returns to ``normal``;
the caller restarts the law in free motion at the last command (no jump).  A configuration
change (:meth:`set_config`) is bumpless: a reaction under way keeps its start and goal and
continues from where it is (soften: its progress fraction; retract: at the new speed); the new
``collision_reaction`` applies to the next collision.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, Optional

import numpy as np

REACTIONS = ('ignore', 'hold', 'soften', 'retract', 'stop_and_resume')
STOPS = ('force_limit', 'speed_limit')
#: the ``reaction`` status code: index in this tuple ('none': nothing taken yet)
TAKEN = ('none',) + REACTIONS + STOPS
STATES = ('normal', 'reacting', 'collided')
NORMAL, REACTING, COLLIDED = 0, 1, 2

#: what the controller does this cycle (:meth:`Reactions.plan`)
STEP = 'step'          # run the law (with ``fd`` / ``q_ref`` from the plan)
COMMAND = 'command'    # send ``target`` (through the envelope) instead of the law's output

_PHASE_ONSET, _PHASE_CONTACT, _PHASE_FREE = 1, 2, 0


@dataclass(frozen=True)
class ReactionConfig:
    """Parameters of :class:`Reactions` (SI units, joint space)."""

    reaction: str = 'soften'        # what a collision does (REACTIONS; README: why soften)
    soften_time: float = 0.5        # soften: the tracked force ramps to zero over this [s]
    retract_distance: float = 0.02  # retract: back away this far from the command [rad]
    retract_speed: float = 0.1      # ... at this speed [rad/s]; also a hard stop's back-off
    stop_force: float = 0.3         # stop_and_resume: the small force held [Nm]
    force_max: float = 25.0         # hard limit: measured |tau_ext_hat| [Nm]
    contact_speed_max: float = 0.4  # hard limit: link speed in onset / contact [rad/s]

    def replace(self, **kw: Any) -> 'ReactionConfig':
        return replace(self, **kw)


def check_reaction(cfg: ReactionConfig) -> list[str]:
    """The reasons ``cfg`` is rejected (empty: accepted), each naming the parameter."""
    r: list[str] = []
    if cfg.reaction not in REACTIONS:
        r.append(f'collision_reaction = {cfg.reaction!r} must be one of {", ".join(REACTIONS)}')
    for name in ('soften_time', 'retract_distance', 'retract_speed', 'force_max',
                 'contact_speed_max'):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0:
            r.append(f'{name} = {v!r} must be finite and > 0')
    v = cfg.stop_force
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
        r.append(f'stop_force = {v!r} must be finite and >= 0')
    elif not r and cfg.stop_force >= cfg.force_max:
        r.append(f'stop_force {cfg.stop_force:g} must be below force_max {cfg.force_max:g} Nm')
    if not r and cfg.retract_speed > cfg.contact_speed_max:
        r.append(f'retract_speed {cfg.retract_speed:g} must not exceed contact_speed_max '
                 f'{cfg.contact_speed_max:g} rad/s: the retreat would trip the speed limit')
    return r


@dataclass
class Plan:
    """One cycle's decision: ``mode`` STEP (run the law on ``fd``, ``q_ref``) or COMMAND
    (send ``target`` through the envelope instead); ``reason`` for the status."""

    mode: str
    fd: Any = None
    q_ref: Any = None
    target: Optional[np.ndarray] = None
    reason: str = ''


class Reactions:
    """The reaction state machine for ``n`` joints on surface sides ``side`` (+1 / -1).

    ``collision(active, residual)`` stores the detector's latest state; per cycle
    ``plan(dt, fd, q_ref, q_cmd, tau, qd, last)`` (before the law; ``last`` the law's previous
    status: phase, fd_eff, k_env_joint) and ``after(phase)`` (after it); ``reset()``.
    ``state`` (``NORMAL``/``REACTING``/``COLLIDED``), ``taken`` (a ``TAKEN`` name),
    ``events`` (collisions seen), ``log`` (the messages of transitions since the caller last
    cleared it: ``(level, text)``).
    """

    def __init__(self, cfg: ReactionConfig, n: int, side: Any = 1.0) -> None:
        reasons = check_reaction(cfg)
        if reasons:
            raise ValueError('; '.join(reasons))
        self.cfg = cfg
        self.n = int(n)
        self.side = np.broadcast_to(np.asarray(side, dtype=float), (self.n,)).copy()
        self.active = np.zeros(self.n, bool)
        self.residual = np.zeros(self.n)
        self._any = False
        self._was_active = False
        self.events = 0
        self.log: list[tuple[str, str]] = []
        self.taken = 'none'
        self._clear()

    def _clear(self) -> None:
        self.state = NORMAL
        self.elapsed = 0.0
        self.frac = 0.0
        self.q0: Optional[np.ndarray] = None
        self.goal: Optional[np.ndarray] = None
        self.ref: Optional[np.ndarray] = None
        self.moving = False
        self._prev: Optional[np.ndarray] = None

    # ---------------------------------------------------------------- inputs
    def set_config(self, cfg: ReactionConfig) -> list[str]:
        """Apply ``cfg`` bumplessly (module docstring); rejected ones change nothing."""
        reasons = check_reaction(cfg)
        if not reasons:
            old, self.cfg = self.cfg, cfg
            if self.taken == 'retract' and self.state == REACTING and \
                    cfg.retract_distance != old.retract_distance:
                self.goal = self.q0 - self.side * cfg.retract_distance
        return reasons

    def collision(self, active: Any, residual: Any) -> None:
        """The detector's state per joint: ``active`` flags and ``residual`` [Nm]."""
        self.active = np.asarray(active, dtype=bool).reshape(self.n)
        self.residual = np.asarray(residual, dtype=float).reshape(self.n)
        self._any = bool(np.count_nonzero(self.active))

    @property
    def state_name(self) -> str:
        return STATES[self.state]

    @property
    def taken_code(self) -> int:
        return TAKEN.index(self.taken)

    def reset(self) -> str:
        """Back to ``normal`` from any state (the caller restarts the law without a jump)."""
        was = STATES[self.state]
        self._clear()
        self._was_active = self._any     # a collision still standing is no new one
        return was

    # ---------------------------------------------------------------- the cycle
    def _start(self, name: str, q_cmd: np.ndarray, last: Any) -> None:
        c = self.cfg
        self.taken = name
        self.elapsed, self.frac = 0.0, 0.0
        self.q0 = np.array(q_cmd, dtype=float)
        self.goal = self.q0.copy()
        self.moving = False
        self.state = COLLIDED if name == 'hold' or name in STOPS else REACTING
        if name == 'soften':
            tracking = (last.phase == _PHASE_ONSET) | (last.phase == _PHASE_CONTACT)
            f0 = np.where(tracking, np.maximum(np.asarray(last.fd_eff, dtype=float), 0.0), 0.0)
            k = np.maximum(np.asarray(last.k_env_joint, dtype=float), 1e-9)
            self.goal = self.q0 - self.side * f0 / k
        elif name == 'retract':
            self.goal = self.q0 - self.side * c.retract_distance
        elif name == 'stop_and_resume':
            self.ref = self.q0.copy()

    def _hard_limits(self, tau: np.ndarray, qd: Any, last: Any) -> str:
        # every cycle: the common case (all within) in four reductions, ~2 us
        c = self.cfg
        if tau.max() > c.force_max or tau.min() < -c.force_max:
            return 'force_limit'
        if qd is not None and (qd.max() > c.contact_speed_max or
                               qd.min() < -c.contact_speed_max):
            tracking = (last.phase == _PHASE_ONSET) | (last.phase == _PHASE_CONTACT)
            if np.count_nonzero(tracking & (np.abs(qd) > c.contact_speed_max)):
                return 'speed_limit'
        return ''

    def plan(self, dt: float, fd: np.ndarray, q_ref: np.ndarray, q_cmd: np.ndarray,
             tau: np.ndarray, qd: Any, last: Any) -> Plan:
        """This cycle's decision, from the state, the inputs and the law's last status.

        ``fd`` desired force, ``q_ref`` reference, ``q_cmd`` the last command, ``tau`` the
        estimate [Nm], ``qd`` link velocity (None: unknown), ``last`` an ``ImpedanceStatus``.
        """
        c = self.cfg
        if self.taken not in STOPS or self.state == NORMAL:
            stop = self._hard_limits(tau, qd, last)
            if stop:
                self._start(stop, q_cmd, last)
                self.log.append(('error', f'{stop}: {self._limit_text(stop, tau, qd)}; '
                                          'stopped, holding until ~/reset'))
        new = self._any
        rising, self._was_active = new and not self._was_active, new
        if rising:
            self.events += 1
        if rising and self.state == NORMAL:
            joints = [int(i) for i in np.nonzero(self.active)[0]]
            text = (f'collision on joint(s) {joints}: residual '
                    f'{[round(float(v), 3) for v in self.residual[joints]]} Nm')
            if c.reaction == 'ignore':
                self.taken = 'ignore'
                self.log.append(('warning', text + ': ignored (collision_reaction = ignore)'))
            else:
                self._start(c.reaction, q_cmd, last)
                self.log.append(('warning', f'{text}: {c.reaction}' + (
                    '' if c.reaction == 'stop_and_resume' else ', then holding until ~/reset')))
        if self.state == NORMAL:
            return Plan(STEP, fd, q_ref)
        self.elapsed += dt
        name = self.taken
        if name == 'stop_and_resume':
            return Plan(STEP, np.minimum(fd, c.stop_force), self.ref)
        if name == 'soften' and self.state == REACTING:
            self.frac = min(1.0, self.frac + dt / c.soften_time)
            target = self._off(self.q0 + (self.goal - self.q0) * self.frac, q_cmd)
            if self.frac >= 1.0:
                self.state = COLLIDED
            return Plan(COMMAND, target=target, reason='collision: soften')
        if name == 'retract' and self.state == REACTING:
            rest = self._off(self.goal, q_cmd) - q_cmd
            move = np.clip(rest, -c.retract_speed * dt, c.retract_speed * dt)
            stuck = self.moving and not np.count_nonzero(q_cmd != self._prev)  # q limit
            if stuck or not np.count_nonzero(np.abs(rest) > 1e-12):
                self.state = COLLIDED
            self.moving, self._prev = True, np.array(q_cmd, dtype=float)
            return Plan(COMMAND, target=q_cmd + move, reason='collision: retract')
        if name == 'force_limit' and np.count_nonzero(np.abs(tau) > c.force_max):
            return Plan(COMMAND, target=q_cmd - self.side * c.retract_speed * dt,
                        reason='force_limit')
        return Plan(COMMAND, target=np.array(q_cmd, dtype=float),
                    reason=name if name in STOPS else f'collision: {name}')

    def _off(self, target: np.ndarray, q_cmd: np.ndarray) -> np.ndarray:
        """``target`` never toward the surface from the last command sent, ``s (target -
        q_cmd) <= 0``: soften's ramp and retract's goal are fixed at the collision, but a hold
        on stale input or the safety stage may have backed the command off past them since
        (the fuzzer's seed 4012720091: a hold backed the link 3.3 mrad off the surface, and
        soften, resuming its ramp from ``q0``, sent it back in at the envelope's speed)."""
        ahead = self.side * (target - q_cmd) > 0.0
        return np.where(ahead, q_cmd, target) if np.count_nonzero(ahead) else target

    def bound(self, q_cmd: np.ndarray) -> Optional[np.ndarray]:
        """``stop_and_resume``: the law's command limited to ``retract_distance`` away from
        the surface from the collision's command, or None when it is within."""
        if self.state != REACTING or self.taken != 'stop_and_resume':
            return None
        lim = self.q0 - self.side * self.cfg.retract_distance
        over = self.side * (lim - q_cmd) > 0.0
        return np.where(over, lim, q_cmd) if np.count_nonzero(over) else None

    def after(self, phase: np.ndarray) -> None:
        """After the law's step: ``stop_and_resume`` resumes once no collision is active and
        every joint is in free motion (the obstacle left, the contact released)."""
        if self.state == REACTING and self.taken == 'stop_and_resume' and not self._any and \
                not np.count_nonzero(phase != _PHASE_FREE):
            self._clear()
            self.log.append(('info', 'collision over: resuming free motion (stop_and_resume)'))

    def _limit_text(self, stop: str, tau: np.ndarray, qd: Any) -> str:
        if stop == 'force_limit':
            return (f'|external torque| {float(np.max(np.abs(tau))):.3g} Nm above force_max '
                    f'{self.cfg.force_max:g} Nm')
        return (f'link speed {float(np.max(np.abs(qd))):.3g} rad/s in contact above '
                f'contact_speed_max {self.cfg.contact_speed_max:g} rad/s')
