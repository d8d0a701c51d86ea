"""``impedance_controller``: desired force + observer estimate in, position command out.

Subscribes ``joint_states`` (sensor_msgs/JointState), ``external_torque`` (the observer's
JointState, effort = estimated external torque), ``contact`` (std_msgs/Bool), ``desired_force``
(std_msgs/Float64MultiArray, Nm per joint, the paper's Fd), the optional
``reference_position`` (std_msgs/Float64MultiArray, the free-motion trajectory qd; without it qd
holds the position at start) and ``collision`` (the observer's sensor_msgs/JointState named
vector ``<joint>/active``, ``<joint>/residual``, ``<joint>/threshold``, ``<joint>/expected``;
the graded reaction ``collision_reaction`` and the hard limits ``force_max``,
``contact_speed_max``: :mod:`collab_joint_force.core.law.reactions`). Service ``~/reset``
(std_srvs/Trigger): leave the ``collided`` state (any state) for free motion at the last
command, without a jump. Publishes ``position_command`` (std_msgs/Float64MultiArray),
``~/status`` (sensor_msgs/JointState as a named vector: ``name`` = ``<joint>/<field>`` for
:data:`STATUS_FIELDS`, ``position`` the values, stamp = the joint state's), ``~/environment``
(the same form for :data:`ENVIRONMENT_FIELDS`: the law's estimate of the surface, issue 23,
:mod:`collab_joint_force.core.law.environment`), ``expected_torque``
(sensor_msgs/JointState: stamp = the joint state's of the cycle, ``effort`` = the external
torque the law expects the observer to report, :mod:`collab_joint_force.core.law.expect`;
the observer's collision residual subtracts it) and ``/diagnostics``.

It runs on the stamps of its inputs, one cycle per (joint state, estimate) pair of one stamp,
so a lockstep simulation is deterministic. The input rules (pairing, dt, desired force and
reference, the collision reaction, the stamp watchdog and resume) are those of
:class:`~collab_joint_force.core.law.cycle.ControlCycle`, written out once in
:mod:`collab_joint_force.core.law.cycle` and shared with the offline replay; the messages reach
it through :class:`~collab_joint_force.schemas.impedance_controller.ControllerInputs`, the
replay's decoder too. This node adds only a wall-time watchdog: no joint state for about twice
``watchdog_timeout`` of wall time (off on simulated time) marks the inputs stale (the status
says so), and the cycle's resume rule applies when they return.

The law is :mod:`collab_joint_force.core.law.controller`, the parameters
:mod:`collab_joint_force.schemas.impedance_controller`; this node only declares them, hands
the messages to the cycle and publishes.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from collab_joint_force import qos
from collab_joint_force.cdr import DECODERS
from collab_joint_force.core.law.controller import ImpedanceController
from collab_joint_force.core.law.cycle import ControlCycle
from collab_joint_force.core.law.reactions import STATES
from collab_joint_force.core.law.status import PHASE_HOLD, PHASE_NAMES
from collab_joint_force.nodes.runtime import diagnostic_array, LOG_WINDOW, Recurring, run, Throttle
from collab_joint_force.params import Config, NodeParameters
from collab_joint_force.schemas.impedance_controller import (build_controller, ControllerInputs,
                                                             ENVIRONMENT_FIELDS, law_config,
                                                             reaction_config, REACTION_PARAMS,
                                                             SCHEMA, STATUS_FIELDS, validate)


class ImpedanceControllerNode(Node):
    """The controller node; ``node_kwargs`` go to rclpy's Node (context, parameter_overrides).
    The parameter table and the cycle (:meth:`_make_cycle`, :meth:`_make_core`) are the only
    parts the end-effector controller (:mod:`collab_joint_force.nodes.arm_controller`) changes.
    """

    SCHEMA = SCHEMA
    validate = staticmethod(validate)

    def __init__(self, node_name: str = 'impedance_controller', decode: str = 'cdr',
                 **node_kwargs: Any) -> None:
        if decode not in DECODERS:
            raise ValueError(f'decode must be one of {DECODERS}, got {decode!r}')
        super().__init__(node_name, **node_kwargs)
        self.core: Optional[ImpedanceController] = None
        self.params = NodeParameters(self, self.SCHEMA, self.validate, self._apply)
        cfg = self.params.values
        self._js_wall = time.monotonic()
        self._bad = Throttle(1.0)
        self._holds = Recurring(LOG_WINDOW)    # hold episodes: the first in full, then a summary
        self._hold_since: Optional[float] = None
        self._hold_logged = False
        self._osc_seen = 0
        self._last_reason = ''
        self._cmd = Float64MultiArray()
        # the input rules (pairing, watchdog, resume) live in the ControlCycle, shared with the
        # offline replay; the node clock (sim time under use_sim_time) ages the desired force
        self.cyc, self.inputs, names = self._make_cycle(cfg)
        self.status_joints = names
        self.n = len(cfg['joint_names'])
        self._status = JointState()
        self._status.name = [f'{j}/{f}' for j in names for f in STATUS_FIELDS]
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'position_command',
                                             qos.CONTROL_PUB)
        self.status_pub = self.create_publisher(JointState, '~/status', qos.STATE)
        # the law's estimate of the surface (issue 23), a named vector like ~/status
        self._env = JointState()
        self._env.name = [f'{j}/{f}' for j in names for f in ENVIRONMENT_FIELDS]
        self.env_pub = self.create_publisher(JointState, '~/environment', qos.STATE)
        self._expected = JointState()
        self._expected.name = list(cfg['joint_names'])
        self.expected_pub = self.create_publisher(JointState, 'expected_torque',
                                                  qos.CONTROL_PUB)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        # raw: the callbacks get the CDR bytes and decode them (cdr.DECODERS)
        raw = decode == 'cdr'
        self.create_subscription(JointState, 'joint_states', self._on_joint_state,
                                 qos.CONTROL_SUB, raw=raw)
        self.create_subscription(JointState, 'external_torque', self._on_estimate,
                                 qos.CONTROL_SUB, raw=raw)
        self.create_subscription(Bool, 'contact', self.inputs.contact, qos.STATE)
        self.create_subscription(Float64MultiArray, 'desired_force', self.inputs.desired_force,
                                 qos.CONTROL_SUB)
        self.create_subscription(Float64MultiArray, 'reference_position',
                                 self.inputs.reference, qos.CONTROL_SUB)
        self.create_subscription(JointState, 'collision', self.inputs.collision, qos.STATE)
        self.create_service(Trigger, '~/reset', self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(max(cfg['watchdog_timeout'], 0.005), self._on_watchdog, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    def _make_cycle(self, cfg: Config) -> tuple:
        """(the cycle, its input decoder, the joint names of ``~/status``)."""
        names = list(cfg['joint_names'])
        cyc = ControlCycle(self.core, len(names), self.params, reaction_config(cfg), self._now,
                           self._publish, self._reject, self._log_transition)
        return cyc, ControllerInputs(cyc, names, self._reject), names

    def _make_core(self, cfg: Config) -> ImpedanceController:
        return build_controller(cfg)

    def _law_config(self, cfg: Config) -> Any:
        return law_config(cfg)

    # ---------------------------------------------------------------- parameters
    def _apply(self, cfg: Config, changed: Dict[str, Any]) -> None:
        if self.core is None:
            self.core = self._make_core(cfg)
            return
        reasons = self.core.set_config(self._law_config(cfg))
        if any(k in changed for k in REACTION_PARAMS):
            reasons += self.cyc.configure(reaction_config(cfg))
        if reasons:  # validated before; a core refusal here is a bug worth shouting about
            self.get_logger().error('controller refused validated parameters: '
                                    + '; '.join(reasons))

    # ---------------------------------------------------------------- inputs
    def _on_joint_state(self, msg: Any) -> None:
        if self.inputs.joint_state(msg):
            self._js_wall = time.monotonic()   # only good joint states keep the watchdog quiet

    def _on_estimate(self, msg: Any) -> None:
        self.inputs.estimate(msg)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_reset(self, _request: Trigger.Request,
                  response: Trigger.Response) -> Trigger.Response:
        was = self.cyc.reset()
        response.success = True
        response.message = f'reset from {was}: free motion at the last command'
        return response

    # ---------------------------------------------------------------- the cycle state
    @property
    def holds(self) -> int:
        return self.cyc.holds

    @property
    def cycles(self) -> int:
        return self.cyc.cycles

    def _on_watchdog(self) -> None:
        """Wall-time check of joint_states: report only. Without joint states there is
        nothing to command from (the drive's servo keeps holding the last command), and a
        command sent on a wall timer would advance a lockstep simulation out of turn. Off on
        simulated time, where a slow wall clock says nothing about the inputs."""
        if not self.cyc.started or self.get_parameter('use_sim_time').value:
            return  # on simulated time staleness is judged on stamps only
        if time.monotonic() - self._js_wall > self.params['watchdog_timeout'] * 2 + 0.05:
            if not self.cyc.stale:
                self.get_logger().warning('joint_states stale: holding the last command')
            self.cyc.inputs_stale('joint_states stale')

    def _publish(self, q_cmd: np.ndarray, status: Any, t_stamp_ns: Optional[int],
                 expected: Optional[np.ndarray] = None) -> None:
        """The command, the expectation (``expected``: per joint [Nm]; None: the law's own),
        the environment and the status of one cycle."""
        st = self._status
        if t_stamp_ns is not None:
            st.header.stamp.sec, st.header.stamp.nanosec = divmod(t_stamp_ns, 1_000_000_000)
            # before the command: in lockstep the command makes the next joint state, and
            # the observer must hold this expectation when that one arrives
            ex = self._expected
            ex.header.stamp.sec, ex.header.stamp.nanosec = st.header.stamp.sec, \
                st.header.stamp.nanosec
            ex.effort = (status.expected if expected is None else expected).tolist()
            self.expected_pub.publish(ex)
        self._cmd.data = q_cmd.tolist()
        self.cmd_pub.publish(self._cmd)
        if self.env_pub.get_subscription_count():
            # NaN before the first contact (no estimate: the status's environment is None)
            env = getattr(status, 'environment', None)
            self._env.header.stamp = st.header.stamp
            self._env.position = ([math.nan] * len(self._env.name) if env is None else
                                  np.array([getattr(env, f) for f in ENVIRONMENT_FIELDS],
                                           dtype=float).T.ravel().tolist())
            self.env_pub.publish(self._env)
        if not self.status_pub.get_subscription_count():
            return   # nobody listens (volatile: nobody could later): 1 us, not 20
        st.position = self.cyc.status_table(status).tolist()
        self.status_pub.publish(st)

    def _reject(self, reason: str) -> None:
        self._last_reason = reason
        if self._bad.hit(time.monotonic()):
            self.get_logger().warning(reason)

    def _log_transition(self, level: str, text: str) -> None:
        """A hold ('warning') or its resume ('info'): the first hold of a ``LOG_WINDOW`` and its
        resume are logged, the others counted with their duration (wall time) and told in one
        line by the diagnostics timer (an rclpy log call costs 0.3-1.6 ms, several cycles,
        when inputs flap; the diagnostics count every hold)."""
        now = time.monotonic()
        if text.startswith(('collision', 'reset from', 'force_limit', 'speed_limit')):
            self._log_reaction(level, text)   # rare, each told in full
            return
        if level == 'info':   # one severity per call site: rclpy raises otherwise
            if self._hold_since is not None:
                self._holds.length(now - self._hold_since)
                self._hold_since = None
            if self._hold_logged:
                self.get_logger().info(text)
            self._hold_logged = False
        else:
            self._hold_since = now
            self._hold_logged = self._holds.occur(now)
            if self._hold_logged:
                self.get_logger().warning(text)

    def _log_reaction(self, level: str, text: str) -> None:
        log = self.get_logger()
        if level == 'error':   # one severity per call site: rclpy raises otherwise
            log.error(text)
        elif level == 'warning':
            log.warning(text)
        else:
            log.info(text)

    def _publish_diagnostics(self) -> None:
        folded = self._holds.summary(time.monotonic())
        if folded:
            state = f'holding position: {self.cyc.stale}' if self.cyc.stale else 'running'
            self.get_logger().warning(f'holds: {folded}; now {state}')
        st = self.core.last_status
        osc = self.core.osc_events
        if int(osc.sum()) > self._osc_seen:
            self._osc_seen = int(osc.sum())
            self.get_logger().warning(
                'force oscillation: the stiffness estimate was low, raised to '
                f'{[round(float(k)) for k in self.core.k_env]} N/m')
        gave = [n for n, p in zip(self.status_joints, st.phase) if p == PHASE_HOLD]
        r = self.cyc.reactions
        level = 2 if self.cyc.stale or gave or r.state else (1 if self._bad.count else 0)
        collided = (f'collision: {STATES[r.state]} ({r.taken})' + (
            ', call ~/reset to resume' if r.state == 2 else '')) if r.state else ''
        if self.cyc.stale:
            message = f'holding: {self.cyc.stale}' + (f'; {collided}' if collided else '')
        elif collided:
            message = collided
        elif gave:
            message = (f'gave up on {gave}: |Fd - F| above ef_max for ef_max_time; backed '
                       'off to F <= Fd and holding until restarted')
        else:
            message = self._last_reason or 'ok'
        values = {'cycles': self.cycles, 'holds': self.holds, 'rejected': self._bad.count,
                  'hold_episodes': self._holds.count,
                  'longest_hold_s': round(self._holds.longest, 4),
                  'law': self.params['law'],
                  'phase': [PHASE_NAMES[int(p)] for p in st.phase],
                  'force_error': list(np.round(st.ef, 4)),
                  'stiffness_estimate_N_per_m': list(np.round(st.k_env, 1)),
                  'oscillations': [int(v) for v in osc],
                  'collision_state': STATES[r.state], 'reaction_taken': r.taken,
                  'collision_reaction': self.params['collision_reaction'],
                  'collisions': r.events,
                  'last_rejected': self._last_reason}
        self.diag_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_name()}: impedance controller',
            'collab_joint_force', level, message, values))


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force impedance_controller [--ros-args ...]``."""
    return run(lambda ns: ImpedanceControllerNode(decode=ns.decode),
               'Variable impedance force controller.', argv)


if __name__ == '__main__':
    sys.exit(main())
