"""``sim_bridge``: the simulated collaborative joint behind ROS topics, like a hardware bridge.

Publishes ``joint_states`` (sensor_msgs/JointState: position = link encoder [rad], velocity
[rad/s], effort = measured joint torque [Nm]; its step is the read-only parameter
``torque_resolution`` (at startup), in ``/diagnostics``, and on the ``torque_resolution`` topic
(std_msgs/Float64MultiArray, one entry per joint [Nm]; reliable, transient_local, published at
startup and whenever a parameter change alters it)) and ``~/ground_truth``
(sensor_msgs/JointState used as a named vector: ``name`` holds :data:`TRUTH_FIELDS`,
``position`` their values; for evaluation only, the observer and controller never read it).
Subscribes ``position_command`` (std_msgs/Float64MultiArray, one entry per joint, as
ros2_control's forward_position_controller; ``command_joints``: one per joint named there,
the others keeping their command).

Two clock modes (``mode``, fixed at startup):

* ``wall``: a steady timer at ``rate``; the plant advances by the real elapsed time and stamps
  are the node's clock (what a hardware bridge does).
* ``lockstep``: simulated time. The bridge publishes ``/clock`` and a joint state, then waits for
  the position command computed from it and advances one period as soon as it arrives (or after
  ``lockstep_timeout`` of wall time when nobody answers), so a closed loop runs as fast as its
  consumers allow and repeats exactly.

``paused`` (runtime, as Gazebo's pause) freezes the plant. A lockstep bridge started with
``-p paused:=true`` publishes nothing until it is unpaused (``ros2 param set /sim_bridge paused
false``), so a recorder or a driver in another process can connect first and miss nothing.

``robot: panda`` simulates the 7-joint arm instead (:mod:`collab_joint_force.arm.plant`: each
joint the flexible joint, a contact plane under the flange): ``joint_states`` and
``position_command`` carry one entry per joint, ``torque_resolution`` one per joint, and
``~/ground_truth`` names ``<joint>/<field>`` per joint (``ARM_TRUTH_JOINT``) then the contact's
fields (``ARM_TRUTH_GLOBAL``).

The physics is :mod:`collab_joint_force.core.sim.plant` (the arm's
:mod:`collab_joint_force.arm.plant`), the parameters
:mod:`collab_joint_force.schemas.sim_bridge`; this node only declares them, converts messages
and publishes.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Dict, List, Optional

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from collab_joint_force import qos
from collab_joint_force.conversions import MessageError, float_array, sec_to_stamp
from collab_joint_force.core.sim.plant import FlexibleJointPlant
from collab_joint_force.core.sim.plant_config import torque_resolution
from collab_joint_force.nodes.runtime import Throttle, diagnostic_array, run
from collab_joint_force.params import Config, NodeParameters
from collab_joint_force.schemas.sim_bridge import (ARM_TRUTH_GLOBAL, ARM_TRUTH_JOINT, arm_plant,
                                                   arm_surface, command_index, environment,
                                                   joint_names,
                                                   PLANT_FIELDS, plant_config, SCHEMA,
                                                   TRUTH_FIELDS, validate)


class SimBridge(Node):
    """The bridge node; ``node_kwargs`` go to rclpy's Node (context, parameter_overrides)."""

    def __init__(self, node_name: str = 'sim_bridge', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.plant: Any = None
        self.arm = False                 # robot panda (set by _apply from the parameters)
        self.params = NodeParameters(self, SCHEMA, validate, self._apply)
        cfg = self.params.values
        self.params.declare_derived(
            'torque_resolution', float(np.max(self._resolutions())),
            'step of the reported effort at startup: one count of the coarser encoder across '
            'the transmission stiffness (joint_torque), 0 for the unquantized simulated '
            'motor current; give it to the observer (diagnostics: the current value)', 'Nm')
        self.period = 1.0 / cfg['rate']
        self.lockstep = cfg['mode'] == 'lockstep'
        self.q_cmd: Any = self.plant.q_cmd.copy() if self.arm else cfg['q0']
        self.n = self.plant.n if self.arm else 1
        self._cmd_idx = np.array(command_index(cfg))   # position_command's joints
        self.steps = 0
        self.commands = 0
        self.clamped = 0
        self._bad = Throttle(1.0)
        self._last_reason = ''
        self._cmd_time = -math.inf       # plant time of the last command
        self._awaiting = False           # lockstep: published, waiting for the command
        self._published_wall = time.monotonic()
        self._wall_last: Optional[float] = None
        self._js = JointState()
        self._js.name = joint_names(cfg)
        self._truth = JointState()
        self._truth.name = ([f'{j}/{f}' for j in self._js.name for f in ARM_TRUTH_JOINT]
                            + list(ARM_TRUTH_GLOBAL)) if self.arm else list(TRUTH_FIELDS)
        self._clock_msg = ClockMsg()
        self.js_pub = self.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.truth_pub = self.create_publisher(JointState, '~/ground_truth', qos.STATE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        self.resolution_pub = self.create_publisher(Float64MultiArray, 'torque_resolution',
                                                    qos.LATCHED)
        self._resolution: Optional[float] = None
        self._publish_resolution()
        self.clock_pub = (self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
                          if self.lockstep else None)
        self.cmd_sub = self.create_subscription(Float64MultiArray, 'position_command',
                                                self._on_command, qos.CONTROL_SUB)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            self.create_timer(min(cfg['lockstep_timeout'], 0.05), self._on_lockstep_timer,
                              clock=steady)
        else:
            self.create_timer(self.period, self._on_wall_tick, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    # ---------------------------------------------------------------- parameters
    def _apply(self, cfg: Config, changed: Dict[str, Any]) -> None:
        self.arm = cfg['robot'] == 'panda'
        if self.arm:
            self._apply_arm(cfg, changed)
            return
        surface, disturbance = environment(cfg)
        if self.plant is None:
            self.plant = FlexibleJointPlant(plant_config(cfg), surface, disturbance,
                                            seed=cfg['seed'])
            self.plant.reset(cfg['q0'])
            return
        if set(changed) & PLANT_FIELDS:
            self.plant.set_config(plant_config(cfg))
            self._publish_resolution()
        self.plant.set_surface(surface)
        self.plant.set_disturbance(disturbance)

    def _apply_arm(self, cfg: Config, changed: Dict[str, Any]) -> None:
        if self.plant is None:
            self.plant = arm_plant(cfg)
            self._arm_ee0 = self.plant.truth().ee
            return
        if set(changed) & PLANT_FIELDS:
            self.get_logger().warning('robot panda: plant parameters are fixed at startup')
        self.plant.set_surface(arm_surface(cfg, float(self._arm_ee0[2]), self._arm_ee0[:2]))

    def _resolutions(self) -> Any:
        return (self.plant.torque_resolution() if self.arm
                else [torque_resolution(self.plant.config)])

    def _publish_resolution(self) -> None:
        """``torque_resolution`` (latched) when it differs from the last one published."""
        value = [float(v) for v in self._resolutions()]
        if value != self._resolution:
            self._resolution = value
            self.resolution_pub.publish(Float64MultiArray(data=value))

    # ---------------------------------------------------------------- stepping
    def _advance(self, dt: float) -> None:
        self.plant.step(dt, self.q_cmd)
        self.steps += 1

    def _publish_state(self, stamp_s: float) -> None:
        m = self.plant.measure()
        js = self._js
        sec_to_stamp(stamp_s, js.header.stamp)
        if self.arm:
            js.position, js.velocity = m.position.tolist(), m.velocity.tolist()
            js.effort = m.effort.tolist()
        else:
            js.position, js.velocity, js.effort = [m.position], [m.velocity], [m.effort]
        if self.clock_pub is not None:
            self._clock_msg.clock = js.header.stamp
            self.clock_pub.publish(self._clock_msg)
        self.js_pub.publish(js)
        if not self.truth_pub.get_subscription_count():
            return   # nobody listens (volatile: nobody could later): 1 us, not 20
        g = self.plant.truth()
        self._truth.header.stamp = js.header.stamp
        if self.arm:
            per_joint = np.column_stack((g.q, g.qd, g.tau_j, g.tau_m, g.tau_ext, self.q_cmd))
            self._truth.position = per_joint.ravel().tolist() + [
                g.force, g.penetration, g.s, g.stiffness, *g.ee.tolist()]
        else:
            self._truth.position = [g.q, g.qd, g.theta, g.tau_j, g.tau_m, g.tau_ext,
                                    g.contact_force, g.penetration, float(g.in_contact), g.qe,
                                    g.kv, g.disturbance, float(self.q_cmd)]
        self.truth_pub.publish(self._truth)

    def _lockstep_step(self) -> None:
        self._advance(self.period)
        self._awaiting = True
        self._published_wall = time.monotonic()
        self._publish_state(self.plant.t)

    def _on_lockstep_timer(self) -> None:
        if self.params['paused']:
            return
        waited = time.monotonic() - self._published_wall
        if not self._awaiting or waited >= self.params['lockstep_timeout']:
            self._lockstep_step()

    def _on_wall_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if self.params['paused']:
            self._wall_last = now            # frozen: no catch-up step once unpaused
            self._publish_state(now)
            return
        if self._wall_last is not None:
            # a late tick advances by the real elapsed time, bounded so a stall cannot
            # produce one giant integration step
            self._advance(min(max(now - self._wall_last, 0.0), 10 * self.period))
        self._wall_last = now
        self._publish_state(now)

    # ---------------------------------------------------------------- commands
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            q = float_array(msg, len(self._cmd_idx), 'position_command')
        except MessageError as exc:
            self._reject(str(exc))
            return
        if self.arm and len(self._cmd_idx) != self.n:
            full = self.q_cmd.copy()      # command_joints: the others keep their command
            full[self._cmd_idx] = q
            q = full
        if self.arm:
            lo, hi = self.plant.model.q_lower, self.plant.model.q_upper
        else:
            lo, hi = self.params['q_min'], self.params['q_max']
        clipped = np.clip(q, lo, hi)
        if np.any(clipped != q):
            self.clamped += 1
            self._reject(f'position_command {np.asarray(q).tolist()} rad outside the limits '
                         f'{np.asarray(lo).tolist()} .. {np.asarray(hi).tolist()}: clamped')
        self.q_cmd = clipped.copy() if self.arm else float(clipped[0])
        self.commands += 1
        self._cmd_time = self.plant.t
        if self.lockstep and self._awaiting and not self.params['paused']:
            self._lockstep_step()

    def _reject(self, reason: str) -> None:
        self._last_reason = reason
        if self._bad.hit(time.monotonic()):
            self.get_logger().warning(reason)

    def command_stale(self) -> bool:
        """True when no command arrived within ``command_timeout`` of plant time."""
        return self.plant.t - self._cmd_time > self.params['command_timeout']

    def _publish_diagnostics(self) -> None:
        stale = self.command_stale() and not self.params['paused']
        level = 1 if (stale or self._bad.count) else 0
        message = 'command stale: servo holds the last command' if stale else (
            self._last_reason or ('paused' if self.params['paused'] else 'ok'))
        g = self.plant.truth()
        force = g.force if self.arm else g.contact_force
        values = {'steps': self.steps, 'sim_time': f'{self.plant.t:.4f}',
                  'commands': self.commands, 'rejected': self._bad.count,
                  'clamped': self.clamped,
                  'q_cmd': ' '.join(f'{v:.6f}' for v in np.atleast_1d(self.q_cmd)),
                  'in_contact': force > 0.0, 'contact_force': f'{force:.4f}',
                  'paused': self.params['paused'],
                  'effort_source': self.plant.config.effort_source,
                  'torque_resolution': ' '.join(f'{v:.4g}' for v in self._resolutions()),
                  # matched endpoints: who is connected (a late-discovered node shows here)
                  'joint_states_subscribers': self.js_pub.get_subscription_count(),
                  'command_publishers': self.cmd_sub.get_publisher_count()}
        self.diag_pub.publish(diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_name()}: sim joint',
            'collab_joint_force/sim', level, message, values))


def main(argv: Optional[List[str]] = None) -> int:
    """``ros2 run collab_joint_force sim_bridge [--ros-args ...]``."""
    return run(lambda ns: SimBridge(), 'Simulated collaborative joint bridge node.', argv)


if __name__ == '__main__':
    sys.exit(main())
