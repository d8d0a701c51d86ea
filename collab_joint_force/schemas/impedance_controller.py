"""The ``impedance_controller`` node's parameters: schema, whole-configuration check, the
core's objects from a configuration, the layout of ``~/status`` and the decoding of the inputs.

No rclpy: the node (:mod:`collab_joint_force.nodes.impedance_controller`), the offline replay
(:mod:`collab_joint_force.replay.controller_stage`), the sweep and the scenario loader all read
the table here. Every parameter the law reads takes its default from
:class:`~collab_joint_force.core.law.config.ImpedanceConfig` (``expected_period`` from its
``dt_nominal``), so the shipped tuning is written once, in the core. The node and the replay
build their controller with :func:`build_controller` and decode their messages into the
:class:`~collab_joint_force.core.law.cycle.ControlCycle` with :class:`ControllerInputs`, so
neither writes a rule of its own.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, List, Optional, Sequence

import numpy as np

from collab_joint_force.cdr import decode_bool, decode_float64_array, decode_joint_state
from collab_joint_force.conversions import (collision_arrays, estimate_array, float_array,
                                            JointMatcher, joint_state_arrays, MessageError,
                                            stamp_key)
from collab_joint_force.core.law.config import (check_params, ImpedanceConfig, LINK_LENGTH,
                                                SURFACE_SIDE)
from collab_joint_force.core.law.controller import ImpedanceController
from collab_joint_force.core.law.cycle import ControlCycle
from collab_joint_force.core.law.reactions import check_reaction, ReactionConfig, REACTIONS
from collab_joint_force.core.observer.momentum import ObserverParams
from collab_joint_force.params import Config, Param

#: the fields of ``~/status`` per joint (``name`` = ``<joint>/<field>``); ``collision``: the
#: reactions' state, index in core.reactions.STATES (0 normal, 1 reacting, 2 collided);
#: ``reaction``: the last one taken, index in core.reactions.TAKEN (0 none)
STATUS_FIELDS = ('phase', 'ef', 'fd_eff', 'force', 'k_env', 'damping', 'phi', 'clamped',
                 'held', 'stale', 'approach_speed', 'collision', 'reaction')
#: the fields of ``~/environment`` per joint (``name`` = ``<joint>/<field>``, in ``position``):
#: the law's estimate of the surface (core.law.environment.EnvironmentEstimate), NaN where
#: no contact was made; ``in_hand`` 1 where the command uses it; ``beyond`` 1 where the
#: surface moves beyond what the loop can follow (core.law.environment.beyond)
ENVIRONMENT_FIELDS = ('qe', 'qe_std', 've', 've_std', 'ae', 'k', 'k_std', 'in_hand',
                      'beyond')
_LAW_FIELDS = {f.name for f in dataclasses.fields(ImpedanceConfig)}
_LAW = ImpedanceConfig()     # the shipped tuning: the defaults below
_RX = ReactionConfig()       # the shipped reactions and hard limits
_OBS = ObserverParams()      # the shipped observer: its max_gap is restart_gap's default
#: node parameter -> ReactionConfig field
REACTION_PARAMS = {'collision_reaction': 'reaction', 'soften_time': 'soften_time',
                   'retract_distance': 'retract_distance', 'retract_speed': 'retract_speed',
                   'stop_force': 'stop_force', 'force_max': 'force_max',
                   'contact_speed_max': 'contact_speed_max'}

SCHEMA = [
    Param('joint_names', ['joint1'], 'joints to control, matched by name', read_only=True),
    Param('link_length', LINK_LENGTH, 'link length, converts N/m at the link end to Nm/rad', 'm',
          0.01, 5.0, read_only=True),
    Param('surface_side', SURFACE_SIDE, '+1: the environment lies toward +q, -1: toward -q', '',
          -1, 1, read_only=True),
    Param('law', _LAW.law, 'force law: adaptive = variable impedance (ours), constant = '
          'the constant-impedance baseline', choices=('adaptive', 'constant')),
    Param('M', _LAW.M, 'admittance inertia (paper Table 1)', 'Nm s^2/rad', 1e-3, 1e3),
    Param('B', _LAW.B, 'admittance damping (paper Table 1)', 'Nm s/rad', 1e-2, 1e4),
    Param('Kv', _LAW.Kv, 'nominal environment stiffness at the link end (need not be right)',
          'N/m', 10.0, 1e7),
    Param('sigma', _LAW.sigma, 'adaptive damping update rate', '1/sample', 0.0, 10.0),
    Param('k_design', _LAW.k_design, 'stiffness at which M and B apply unscaled', 'N/m', 10.0,
          1e7),
    Param('K_free', _LAW.K_free, 'free-motion stiffness toward the reference', 'Nm/rad', 0.0,
          1e5),
    Param('ve_ff', _LAW.ve_ff, "surface velocity feedforward: the surface's own motion, "
          'estimated from the link and force rates, fed forward and predicted (0 = off, the '
          'law as before it)', '', 0.0, 1.0),
    # the explicit surface estimate and the command from it (core/law/environment.py,
    # core/law/surface.py; issue 23)
    Param('env_command', _LAW.env_command, 'command from the predicted surface: follow the '
          "surface estimate's position predicted over the loop's delay plus Fd / k_hat, and "
          're-contact at its pace (false: the admittance alone, the law before issue 23)'),
    Param('env_q_jerk', _LAW.env_q_jerk, "surface estimate: spectral density of the surface's "
          'jerk (how fast it may change its motion)', '(rad/s^3)^2 s', 0.0, 1e8),
    Param('env_q_logk', _LAW.env_q_logk, 'surface estimate: random walk of ln k (how fast the '
          'stiffness may change)', '1/s', 0.0, 1e3),
    Param('env_r', _LAW.env_r, 'surface estimate: noise std of its force measurement (the '
          'joint torque and the observer combined)', 'Nm', 1e-4, 10.0),
    Param('env_std_v', _LAW.env_std_v, "surface estimate: prior std of the surface's velocity at "
          'a first contact (small: a still surface is the likelier, the joint approaching '
          'a receding one the rarer)', 'rad/s', 1e-5, 10.0),
    Param('env_k_gate', _LAW.env_k_gate, 'the command uses the surface estimate once the std '
          'of its ln k is below this', '', 1e-3, 10.0),
    Param('env_memory', _LAW.env_memory, 'after a contact loss the command follows the '
          'estimated surface this long', 's', 0.0, 10.0),
    Param('env_slew', _LAW.env_slew, 'the command from the predicted surface moves at most this '
          'fast relative to it (the joint torque carries the link inertia: a jerk of the '
          'command feeds back through the estimate)', 'rad/s', 1e-4, 100.0),
    Param('env_ki', _LAW.env_ki, 'integral gain on the force error remaining with the command '
          'from the predicted surface', '1/s', 0.0, 100.0),
    Param('approach_speed', _LAW.approach_speed, 'guarded approach: with a desired force set '
          'and no contact flagged, the command moves toward the surface at most this fast '
          '(0.01 rad/s = 2.5 mm/s at 0.25 m)', 'rad/s', 1e-4, 1.0),
    Param('ramp_tau', _LAW.ramp_tau, 'time constant of the desired-force ramp at onset and on '
          'steps', 's', 1e-3, 10.0),
    Param('obs_wn', _LAW.obs_wn, 'observer bandwidth sqrt(Ka) the law compensates', 'rad/s',
          0.0, 1e4),
    Param('lag_comp', _LAW.lag_comp, 'observer and servo lag compensation of the adaptive law '
          '(none = the paper read literally)', choices=('predict', 'none')),
    Param('k_env_max', _LAW.k_env_max, 'stiffest surface this configuration is meant for: '
          'fixed-gain laws (constant) are only stable below about 1.1e4 N/m with B = 45', 'N/m',
          10.0, 1e7),
    # collisions (core/law/reactions.py; README "Collisions"): what a collision does, at run time
    Param('collision_reaction', _RX.reaction, 'what an unexpected collision does: ignore (log '
          'only), hold (freeze the command), soften (ramp the tracked force to zero over '
          'soften_time, keeping contact), retract (back away from the surface by '
          'retract_distance), stop_and_resume (paper 5.1: hold with stop_force, resume when '
          'the obstacle leaves); all but ignore and stop_and_resume stay collided until '
          '~/reset', choices=REACTIONS),
    Param('soften_time', _RX.soften_time, 'soften: the tracked force ramps to zero over this',
          's', 0.01, 10.0),
    Param('retract_distance', _RX.retract_distance, 'retract: back away from the surface this '
          'far from the command at the collision (0.02 rad = 5 mm at 0.25 m); also how far '
          'stop_and_resume yields to a push', 'rad', 1e-4, 0.5),
    Param('retract_speed', _RX.retract_speed, 'retract: at this speed (0.1 rad/s = 25 mm/s at '
          '0.25 m; at most contact_speed_max); also the back-off of a force_max stop', 'rad/s',
          1e-3, 1.0),
    Param('stop_force', _RX.stop_force, 'stop_and_resume: the small force held against the '
          'obstacle', 'Nm', 0.0, 10.0),
    # the safety envelope: fixed at startup, never widened from the open graph
    Param('q_min', _LAW.q_min, 'lowest position command', 'rad', -2 * math.pi, 2 * math.pi,
          read_only=True),
    Param('q_max', _LAW.q_max, 'highest position command', 'rad', -2 * math.pi, 2 * math.pi,
          read_only=True),
    Param('v_max', _LAW.v_max, 'command velocity limit', 'rad/s', 1e-3, 100.0, read_only=True),
    Param('step_max', _LAW.step_max, 'command step limit per cycle', 'rad', 1e-6, 1.0,
          read_only=True),
    Param('fd_max', _LAW.fd_max, 'largest desired force accepted (larger is clamped)', 'Nm',
          0.0, 1e3, read_only=True),
    Param('ef_max', _LAW.ef_max, 'force error beyond which the joint gives up and holds', 'Nm',
          1e-3, 1e3, read_only=True),
    Param('ef_max_time', _LAW.ef_max_time, 'how long ef_max may be exceeded before holding',
          's', 0.0, 10.0, read_only=True),
    Param('backoff_speed', _LAW.backoff_speed, 'having given up, the command backs away from '
          'the surface at this speed while the force exceeds Fd, then holds', 'rad/s', 1e-4,
          1.0, read_only=True),
    Param('release_travel', _LAW.release_travel, 'extra travel allowed after contact is lost',
          'rad', 0.0, 1.0, read_only=True),
    Param('force_max', _RX.force_max, 'hard limit: a measured external torque above this '
          'stops whatever collision_reaction says (backing off while above), collided until '
          '~/reset (25 Nm = 100 N at 0.25 m: README "Collisions", ISO/TS 15066)', 'Nm', 0.1,
          1e3, read_only=True),
    Param('contact_speed_max', _RX.contact_speed_max, 'hard limit: a link speed above this in '
          'contact stops whatever collision_reaction says, collided until ~/reset (0.4 rad/s '
          '= 0.1 m/s at 0.25 m)', 'rad/s', 1e-3, 100.0, read_only=True),
    Param('watchdog_timeout', 0.01, 'inputs older than this hold the joint', 's', 1e-3,
          10.0, read_only=True),
    Param('resume_settle', 0.3, 'after a stale input returns from a gap longer than '
          'restart_gap, keep holding this long (stamp time) so a restarted observer settles '
          'first', 's', 0.0, 10.0, read_only=True),
    Param('restart_gap', _OBS.max_gap, 'a gap of the inputs longer than this (stamp time) '
          'is taken for an observer restart: after it the hold lasts resume_settle and the '
          "hold's model of the estimate's lag restarts; after a shorter one (a late or lost "
          "message) the controller resumes at once. The observer's max_gap: not longer",
          's', 0.0, 10.0, read_only=True),
    Param('desired_force_timeout', 2.0, 'a desired force older than this ramps to zero', 's',
          1e-2, 1e3, read_only=True),
    Param('expected_period', _LAW.dt_nominal, 'nominal joint_states period, for the stability '
          'checks', 's', 1e-5, 1.0, read_only=True),
]


def law_config(cfg: Config) -> ImpedanceConfig:
    """The core's configuration from a node configuration."""
    kw = {k: v for k, v in cfg.items() if k in _LAW_FIELDS}
    kw['dt_nominal'] = cfg['expected_period']
    return ImpedanceConfig(**kw)


def reaction_config(cfg: Config) -> ReactionConfig:
    """The reactions' configuration (core.reactions) from a node configuration."""
    return ReactionConfig(**{f: cfg[k] for k, f in REACTION_PARAMS.items()})


def build_controller(cfg: Config) -> ImpedanceController:
    """The law of a (validated) node configuration, one joint per ``joint_names`` entry."""
    return ImpedanceController(law_config(cfg), len(cfg['joint_names']), cfg['link_length'],
                               cfg['surface_side'])


def validate(cfg: Config) -> List[str]:
    """Whole-configuration check: the law's stability condition, the envelope and the
    reactions (``force_max`` above ``fd_max``: every accepted desired force is trackable)."""
    reasons = []
    if cfg['q_min'] >= cfg['q_max']:
        reasons.append(f"q_min {cfg['q_min']:g} must be below q_max {cfg['q_max']:g} rad")
    if cfg['surface_side'] == 0:
        reasons.append('surface_side must be +1 or -1, got 0')
    if not cfg['joint_names']:
        reasons.append('joint_names must name at least one joint')
    if cfg['force_max'] <= cfg['fd_max']:
        reasons.append(f"force_max {cfg['force_max']:g} Nm must be above fd_max "
                       f"{cfg['fd_max']:g} Nm: every accepted desired force must be trackable")
    reasons += [r.replace('reaction =', 'collision_reaction =')
                for r in check_reaction(reaction_config(cfg))]
    return reasons + check_params(law_config(cfg), cfg['expected_period'], cfg['link_length'])


class ControllerInputs:
    """The controller's input messages into its :class:`ControlCycle`, for the node and the
    offline replay alike: each method takes a message (or its CDR bytes), converts it
    (:mod:`collab_joint_force.conversions`: joints matched by name, lengths and finiteness
    checked) and hands the values to ``cyc``; a message that does not convert goes to
    ``reject(reason)`` and changes nothing.

    ``joint_states`` and ``external_torque`` are JointState (``position``, ``velocity``; the
    estimate in ``effort``), ``contact`` a Bool, ``desired_force`` and ``reference_position``
    Float64MultiArray (one entry per joint, or ``commands``), ``collision`` the observer's
    named vector (``<joint>/active``, ``<joint>/residual``); every cycle keys on the header
    stamp [ns].
    """

    def __init__(self, cyc: ControlCycle, joints: Sequence[str],
                 reject: Callable[[str], None], commands: Optional[int] = None) -> None:
        self.cyc, self.reject = cyc, reject
        self.joints = list(joints)
        # entries of desired_force and reference_position: one per joint, or the caller's
        # (the arm's end-effector law takes one of each)
        self.n = len(self.joints) if commands is None else int(commands)
        self.matcher = JointMatcher(self.joints)
        self.et_matcher = JointMatcher(self.joints)

    def joint_state(self, msg: Any) -> bool:
        """A ``joint_states`` message; True when it was valid (and went to the cycle)."""
        try:
            if isinstance(msg, bytes):
                msg = decode_joint_state(msg)
            t, q, qd, eff = joint_state_arrays(msg, self.matcher, need=('position',))
        except MessageError as exc:
            self.reject(f'joint_states: {exc}')
            return False
        # the joint torque judges a hold on a stale estimate (None: not measured; issue 24)
        self.cyc.joint_state(stamp_key(msg.header.stamp), t, q, qd,
                             eff if len(msg.effort) else None)
        return True

    def estimate(self, msg: Any) -> None:
        """An ``external_torque`` message (the observer's estimate)."""
        try:
            if isinstance(msg, bytes):
                msg = decode_joint_state(msg)
            tau = estimate_array(msg, self.et_matcher)
        except MessageError as exc:
            self.reject(f'external_torque: {exc}')
            return
        self.cyc.estimate(stamp_key(msg.header.stamp), tau)

    def contact(self, msg: Any) -> None:
        """A ``contact`` message (the observer's flag, applied to every joint)."""
        if isinstance(msg, bytes):
            try:
                flag = decode_bool(msg)
            except ValueError as exc:
                self.reject(f'contact: {exc}')
                return
        else:
            flag = msg.data
        self.cyc.contact(flag)

    def desired_force(self, msg: Any) -> None:
        """A ``desired_force`` message [Nm per joint]."""
        fd = self._floats(msg, 'desired_force')
        if fd is not None:
            self.cyc.desired_force(fd)

    def reference(self, msg: Any) -> None:
        """A ``reference_position`` message [rad per joint]."""
        q = self._floats(msg, 'reference_position')
        if q is not None:
            self.cyc.reference(q)

    def collision(self, msg: Any) -> None:
        """The observer's ``collision`` named vector: ``<joint>/active`` and
        ``<joint>/residual`` of each controlled joint (others ignored)."""
        try:
            if isinstance(msg, bytes):
                msg = decode_joint_state(msg)
            active, residual = collision_arrays(msg, self.joints)
        except MessageError as exc:
            self.reject(f'collision: {exc}')
            return
        self.cyc.collision(stamp_key(msg.header.stamp), active, residual)

    def _floats(self, msg: Any, what: str) -> Optional[np.ndarray]:
        try:
            if isinstance(msg, bytes):
                msg = decode_float64_array(msg)
            return float_array(msg, self.n, what)
        except ValueError as exc:    # MessageError is one, and so are malformed bytes
            self.reject(str(exc))
            return None
