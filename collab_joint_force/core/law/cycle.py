"""The impedance controller's per-cycle path around the law, shared by the live node, the
offline replay and the closed loop.

No rclpy: the node (:mod:`collab_joint_force.nodes.impedance_controller`) and the bag's
controller stage (:mod:`collab_joint_force.replay.controller_stage`) decode their messages (with
one decoder, ``schemas.impedance_controller.ControllerInputs``), then hand the values to one
:class:`ControlCycle`, and the closed-loop stepper (:mod:`collab_joint_force.core.closed_loop`,
the sweep's loop) calls it with plain arrays, so none can drift from the others. These rules
are written here once; the node, the stage and the loop point to this list:

* one cycle per (``joint_states``, ``external_torque``) pair with the same stamp, taken when the
  second of the two arrives (the last 8 of each are kept); a stamp not after the previous
  cycle's is dropped; the first joint state resets the core and is the reference until a
  ``reference_position`` arrives; the first cycle (dt = 0) repeats the reset command;
* ``dt`` = stamp difference; ``contact`` = the latest ``contact`` flag, on every joint;
  ``desired_force`` = the latest accepted one (negative: refused; above ``fd_max``: clamped),
  replaced by zero once older than ``desired_force_timeout`` on the caller's clock (the node's
  clock live, the bag's log time offline); ``reference_position`` = the latest, clipped to
  [q_min, q_max];
* stamp watchdog: a joint state more than ``watchdog_timeout`` after the newest estimate holds
  the command (``core.hold``) until the inputs are back; after a gap of the estimates longer
  than ``restart_gap`` (stamp time: an observer restarted, which keeps its last estimate
  and needs ~0.13 s at Ka = 2000 to settle on the torque of now) it keeps holding until
  ``resume_settle`` has passed, after a shorter one (a late or lost message of a running
  observer) it resumes at once. ``restart_gap`` defaults to the observer's ``max_gap`` (the
  gap of its joint states that resets it); it must not be longer, or a restart goes unseen.

* collisions (:mod:`collab_joint_force.core.law.reactions`): the observer side's ``collision``
  state enters through :meth:`ControlCycle.collision` (the node decodes the message, offline
  loops call it directly, before the controller's cycle of that stamp) and is acted on at the
  next cycle: the graded reaction and the hard limits decide whether the law runs (with its
  desired force and reference as the reaction sets them) or a reaction's command is sent
  through the envelope (``core.command``); :meth:`ControlCycle.reset` (the node's
  ``~/reset``) returns to free motion at the last command from any state.

* the final safety stage (issue 24, :mod:`collab_joint_force.core.law.safety`,
  ``docs/safety.md``): every command, of a cycle or a hold, passes ``SafetyStage.apply`` in
  ``_send``, the one place that publishes; a hold is judged by the last estimate moved by the
  joint torque's change (``joint_state``'s ``effort``); the core adopts a changed command.

Outputs go through ``publish(q_cmd, status, stamp_ns)`` (one per cycle or hold; the
``~/status`` values of a status are :meth:`ControlCycle.status_table`); rejections through
``reject(reason)``; hold / resume transitions and the reactions' messages through
``transition(level, text)`` (level ``info``, ``warning`` or ``error``). The cycle uses the
controller core only through :class:`ControllerCore`.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, Mapping, Optional, Protocol, Tuple

import numpy as np

from .estimator import Lag2
from .reactions import COLLIDED, COMMAND, ReactionConfig, Reactions
from .safety import PARAMS as SAFETY_PARAMS, SafetyStage, safety_config   # issue 24
from .status import PHASE_CONTACT, PHASE_HOLD, PHASE_ONSET

Publish = Callable[[np.ndarray, Any, Optional[int]], None]

#: issue 23 <-> 24: ``SafetyStage.apply(..., surface=(x_e, v_e))`` limits the approach speed
#: relative to the surface's velocity, in the zone of the estimated surface. Passed while the
#: command follows the predicted surface (``env_command``, off by default): with the admittance
#: in charge, rule 2 keeps judging from the last touch, as measured on the demo and the sweep.


def surface_for_safety(status: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """``(q_e, v_e)`` per joint [rad, rad/s, joint angles] of the law's surface estimate
    (``status.environment``: the surface predicted over the loop's delay is ``qe + ve tau``;
    the estimate itself is passed, NaN where no contact was made), or None without one."""
    env = getattr(status, 'environment', None)
    if env is None:
        return None
    return np.asarray(env.qe, dtype=float), np.asarray(env.ve, dtype=float)


class ControllerCore(Protocol):
    """What :class:`ControlCycle` uses of its core
    (:class:`~collab_joint_force.core.law.controller.ImpedanceController`): no private state."""

    q_out: np.ndarray          # the last command [rad] (n,)
    last_status: Any           # the last ``ImpedanceStatus``

    def reset(self, q_now: np.ndarray) -> None:
        """Start in free motion holding ``q_now``."""

    def step(self, dt: float, q: np.ndarray, qd: np.ndarray, tau_ext: np.ndarray,
             contact: np.ndarray, fd: np.ndarray, q_ref: np.ndarray,
             effort: Optional[np.ndarray] = None) -> Tuple[np.ndarray, Any]:
        """One cycle of the law: ``(q_cmd, status)``."""

    def hold(self, reason: str) -> Tuple[np.ndarray, Any]:
        """Hold the last safe command: ``(q_cmd, status)``."""

    def command(self, dt: float, target: np.ndarray, reason: str) -> Tuple[np.ndarray, Any]:
        """Send ``target`` through the envelope instead of the law (a reaction)."""

    def adopt(self, q_cmd: np.ndarray, reason: str) -> Tuple[np.ndarray, Any]:
        """The command sent was ``q_cmd`` (the safety stage changed it): continue from it."""


def _quiet(*_args: Any) -> None:
    return None


class ControlCycle:
    """Input pairing, watchdog and resume rules around an ``ImpedanceController`` core.

    ``params`` holds the rules' parameters by their node names (``watchdog_timeout``,
    ``restart_gap``, ``resume_settle``, ``desired_force_timeout``, ``fd_max``, ``q_min``,
    ``q_max``, ``surface_side``) and is read at use (a mapping or the node's
    ``NodeParameters``); ``reaction`` configures the collision reactions (:meth:`configure`
    changes it at run time); ``now()`` is the caller's clock [s] for the desired force's age.
    """

    def __init__(self, core: ControllerCore, n: int, params: Mapping[str, Any],
                 reaction: ReactionConfig, now: Callable[[], float], publish: Publish,
                 reject: Callable[[str], None] = _quiet,
                 transition: Callable[[str, str], None] = _quiet) -> None:
        self.core, self.n, self.params, self.now = core, int(n), params, now
        self.publish, self.reject, self.transition = publish, reject, transition
        self._js: Dict[int, tuple] = {}     # stamp ns -> (t, q, qd), the last few
        self._et: Dict[int, np.ndarray] = {}
        self._et_last_ns = -1
        self._t_prev: Optional[float] = None
        self.q_ref: Optional[np.ndarray] = None
        self.started = False    # the first joint state has reset the core
        self.fd = np.zeros(self.n)
        self._fd_time = -math.inf
        self.contact_flags = np.zeros(self.n, dtype=bool)   # per joint: the core's shape
        self.stale = ''
        self._resume_ns: Optional[int] = None
        self._gap_from_ns = -1
        self.cycles = 0
        self.holds = 0
        self.reactions = Reactions(reaction, self.n, params['surface_side'])
        self.collision_ns = -1
        # ---- issue 24: the final safety stage, its inputs when the estimate is stale ----
        self.safety = SafetyStage(self.n)
        self._safety_key: Optional[tuple] = None
        self._safety_cfg: Any = None
        self._sent_ns: Optional[int] = None
        self._tau_ok = np.zeros(self.n)       # the last estimate a cycle used
        self._eff_ok: Optional[np.ndarray] = None   # the lagged joint torque of that cycle
        self._eff_lag: Optional[Lag2] = None
        self._eff_t = 0.0
        self._js_last: Optional[tuple] = None      # (q, qd, effort) of the newest joint state

    def configure(self, reaction: ReactionConfig) -> list[str]:
        """New reaction parameters (a runtime change; bumpless): the reasons refused."""
        return self.reactions.set_config(reaction)

    # ---------------------------------------------------------------- inputs
    def joint_state(self, key: int, t: float, q: np.ndarray, qd: np.ndarray,
                    effort: Optional[np.ndarray] = None) -> None:
        """A valid joint state stamped ``key`` [ns] (``t`` [s]); ``effort`` its joint torque
        [Nm] (None: not measured), the safety stage's load when the estimate is stale."""
        if not self.started:
            # the core starts where the joint is, even when a reference came first
            self.started = True
            self.core.reset(q)
            self.safety.reset(self.core.q_out)
            if self.q_ref is None:
                self.q_ref = q.copy()
        if effort is not None:
            # the joint torque through the observer's lag model (obs_wn): at the last
            # estimate it is what the estimate had seen of it (_load); integrated over a
            # gap the observer integrates (up to restart_gap), not across a longer one
            if self._eff_lag is None:
                self._eff_lag = Lag2(effort.shape, self.params['obs_wn'], 1.0)
                self._eff_lag.y = np.array(effort, dtype=float)
                self._eff_t = t
            gap = t - self._eff_t
            if gap > self.params['restart_gap']:
                # the observer restarted across this gap (reset_mode 'hold': its estimate
                # kept, r' = 0) and has seen nothing of the joint torque's change in it
                self._eff_lag.yd[...] = 0.0
            elif gap > 0.0:
                self._eff_lag.update(effort, gap)
            self._eff_t = t
            effort = (effort, self._eff_lag.y.copy())
        self._js[key] = (t, q, qd, effort)
        self._js_last = (q, qd, effort)
        if len(self._js) > 8:
            del self._js[next(iter(self._js))]
        if key in self._et:
            self._cycle(key)
        elif self._et_last_ns >= 0 and key - self._et_last_ns > \
                self.params['watchdog_timeout'] * 1e9:
            self.hold(key, 'external_torque stale')

    def estimate(self, key: int, tau: np.ndarray) -> None:
        """A valid external torque estimate stamped ``key`` [ns]."""
        self._et_last_ns = max(self._et_last_ns, key)
        self._et[key] = tau
        if len(self._et) > 8:
            del self._et[next(iter(self._et))]
        if key in self._js:
            self._cycle(key)

    def contact(self, flag: bool) -> None:
        """The observer's contact flag, applied to every joint."""
        self.contact_flags = np.full(self.n, bool(flag))

    def collision(self, key_ns: int, active: np.ndarray, residual: np.ndarray) -> None:
        """The observer side's collision state per joint (``active`` flags, ``residual``
        [Nm]) as of the joint state stamped ``key_ns``; acted on from the next cycle. An
        older stamp than the last one applied is dropped."""
        if key_ns < self.collision_ns:
            return
        self.collision_ns = key_ns
        self.reactions.collision(active, residual)

    def reset(self) -> str:
        """Leave any collision state (the node's ``~/reset``): free motion from the last
        command at rest, the reference held there until a new one arrives; returns the
        state left."""
        was = self.reactions.reset()
        q = self.core.q_out.copy()
        self.core.reset(q)
        self.safety.reset(q)
        self.q_ref = q.copy()
        self.transition('info', f'reset from {was}: free motion at the last command')
        return was

    def desired_force(self, fd: np.ndarray) -> None:
        """A desired force of the right length and finite: refused if negative, clamped."""
        if np.any(fd < 0.0):
            self.reject(f'desired_force {fd.tolist()} is negative: the contact cannot pull')
            return
        fd_max = self.params['fd_max']
        if np.any(fd > fd_max):
            self.reject(f'desired_force {fd.tolist()} above fd_max {fd_max:g} Nm: clamped')
            fd = np.minimum(fd, fd_max)
        self.fd = fd
        self._fd_time = self.now()

    def reference(self, q: np.ndarray) -> None:
        """A free-motion reference of the right length and finite, clipped to the limits."""
        lo, hi = self.params['q_min'], self.params['q_max']
        if np.any(q < lo) or np.any(q > hi):
            self.reject(f'reference_position {q.tolist()} outside [{lo:g}, {hi:g}]: clamped')
            q = np.clip(q, lo, hi)
        self.q_ref = q

    def inputs_stale(self, reason: str) -> None:
        """An input is stale by the caller's own check (the node's wall-time watchdog on
        joint_states): cycles hold from now on, as after :meth:`hold` (which calls this),
        and the gap that decides the resume runs from the newest estimate in both cases;
        nothing is published here."""
        if not self.stale:
            self._gap_from_ns = self._et_last_ns
        if reason != self.stale:
            self._resume_ns = None
        self.stale = reason

    # ---------------------------------------------------------------- the cycle
    def _cycle(self, key: int) -> None:
        t, q, qd, eff = self._js.pop(key)
        tau = self._et.pop(key)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        if self._t_prev is not None and dt <= 0.0:
            return  # a repeated or older stamp: that cycle was taken already
        self._t_prev = t
        fd = self._fd_now()
        if self.stale:
            # inputs are back: keep holding until a restarted observer has settled
            if self._resume_ns is None:
                gap = key - self._gap_from_ns
                settle = (self.params['resume_settle']
                          if gap > self.params['restart_gap'] * 1e9 else 0.0)
                self._resume_ns = key + int(settle * 1e9)
            if key < self._resume_ns:
                self.hold(key, self.stale)
                return
            self.transition('info', f'inputs back after: {self.stale}; resuming')
            self.stale = ''
            self._resume_ns = None
            # the desired force's age restarts with the inputs (see _fd_now)
            self._fd_time = max(self._fd_time, self.now())
        if dt <= 0.0:
            q_cmd = self.core.q_out.copy()
            status = self.core.last_status
        else:
            q_cmd, status = self._react(dt, q, qd, tau, fd, None if eff is None else eff[0])
        self.cycles += 1
        self._tau_ok, self._eff_ok = tau, (None if eff is None else eff[1])
        self._send(key, q_cmd, status, tau, qd, q, fd, self.reactions.state == COLLIDED)

    # ---- issue 24: the single publishing point; every command passes the safety stage ----
    def _load(self, effort: Optional[tuple]) -> np.ndarray:
        """The external torque a hold is judged by: the last estimate, moved by the joint
        torque's change since (``tau_ext = G - tau_j`` at rest) when it is measured: the
        joint torque now against what the estimate had seen of it (its lagged value then),
        ``tau = tau_last - (tau_j - H tau_j(k_last))``."""
        if effort is None or self._eff_ok is None:
            return self._tau_ok
        return self._tau_ok - (effort[0] - self._eff_ok)

    def _send(self, key: Optional[int], q_cmd: np.ndarray, status: Any, tau: np.ndarray,
              qd: Any, q: np.ndarray, fd: np.ndarray, latched: bool) -> None:
        dt = (self.params['expected_period'] if key is None or self._sent_ns is None
              else max(key - self._sent_ns, 0) * 1e-9)
        phase = np.asarray(getattr(status, 'phase', -1))
        contact = self.contact_flags | (phase == PHASE_ONSET) | (phase == PHASE_CONTACT)
        latched = latched or bool(np.count_nonzero(phase == PHASE_HOLD))
        key_p = tuple(self.params[k] for k in SAFETY_PARAMS)   # read at use, built on change
        if key_p != self._safety_key:
            self._safety_key, self._safety_cfg = key_p, safety_config(self.params)
        surface = surface_for_safety(status) if self.params['env_command'] else None
        safe = self.safety.apply(self._safety_cfg, dt, q_cmd, tau, qd, q, contact, fd,
                                 latched, surface=surface)
        if np.count_nonzero(safe != q_cmd):
            q_cmd, status = self.core.adopt(safe, 'safety: ' + ', '.join(self.safety.fired))
        if key is not None:
            self._sent_ns = key if self._sent_ns is None else max(key, self._sent_ns)
        self.publish(q_cmd, status, key)

    def _react(self, dt: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
               fd: np.ndarray, effort: Optional[np.ndarray] = None) -> tuple:
        """The law's step (with the joint torque ``effort`` for the surface estimate), or
        what the collision reaction commands instead."""
        r, core = self.reactions, self.core
        plan = r.plan(dt, fd, self.q_ref, core.q_out, tau, qd, core.last_status)
        if r.log:
            for level, text in r.log:
                self.transition(level, text)
            r.log.clear()
        if plan.mode == COMMAND:
            return core.command(dt, plan.target, plan.reason)
        # every input already has the core's (n,) shape: a scalar would make the core
        # broadcast all five (30 us a cycle)
        out = core.step(dt, q, qd, tau, self.contact_flags, plan.fd, plan.q_ref, effort)
        if r.state:
            lim = r.bound(out[0])
            if lim is not None:
                out = core.command(dt, lim, 'collision: stop_and_resume, yield bound')
            r.after(out[1].phase)
            for level, text in r.log:
                self.transition(level, text)
            r.log.clear()
        return out

    def hold(self, key: Optional[int], reason: str) -> None:
        """Hold the last safe command because of ``reason`` and publish it."""
        if not self.stale:
            self.transition('warning', f'holding position: {reason}')
        self.inputs_stale(reason)
        self.holds += 1
        q_cmd, status = self.core.hold(reason)
        q, qd, eff = self._js_last if self._js_last is not None else (q_cmd, None, None)
        self._send(key, q_cmd, status, self._load(eff), qd, q, self._fd_now(), True)

    def _fd_now(self) -> np.ndarray:
        """The desired force in force now: zero once older than ``desired_force_timeout``
        (a publisher gone: the contact is released), except while the inputs are stale and
        for a timeout after they are back: cut off from its inputs the controller cannot tell
        a force publisher gone from a link gone, so the force tracked before (held by the
        hold, as the drive holds it) is kept until the link has had time to bring the
        publisher's word again (a lossy-network run released the contact when the joint states
        came back a moment before the desired force did)."""
        if self.stale or self.now() - self._fd_time <= self.params['desired_force_timeout']:
            return self.fd
        return np.zeros(self.n)

    # ---------------------------------------------------------------- the status
    def status_table(self, status: Any) -> np.ndarray:
        """The ``~/status`` values of ``status`` (the core's ``ImpedanceStatus``) joint-major,
        in ``STATUS_FIELDS`` order, flattened: the law's fields, ``stale`` (the inputs are),
        ``collision`` = the reactions' state (``STATES`` index) and ``reaction`` = the last one
        taken (``TAKEN`` index).

        Every field of the core's ``ImpedanceStatus`` used here is an (n,) array.
        """
        n, r = self.n, self.reactions
        rows = [status.phase, status.ef, status.fd_eff, status.force, status.k_env,
                status.damping, status.phi, status.clamped, status.held,
                np.full(n, 1.0 if self.stale else 0.0), status.approach,
                np.full(n, float(r.state)), np.full(n, float(r.taken_code))]
        # (fields, joints) -> joint-major: 3 us where column_stack takes 20 us
        return np.array(rows, dtype=float).T.ravel()
