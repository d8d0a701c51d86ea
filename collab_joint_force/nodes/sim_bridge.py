"""``sim_bridge``: the simulated collaborative joint behind ROS topics, like a hardware bridge.

Publishes ``joint_states`` (sensor_msgs/JointState: position = link encoder [rad], velocity
[rad/s], effort = measured joint torque [Nm]; its step is the read-only parameter
``torque_resolution`` and in ``/diagnostics``) and ``~/ground_truth`` (sensor_msgs/JointState used
as a named vector: ``name`` holds :data:`TRUTH_FIELDS`, ``position`` their values; for evaluation
only, the observer and controller never read it). Subscribes ``position_command``
(std_msgs/Float64MultiArray, one entry per joint, as ros2_control's forward_position_controller).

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

The physics is :mod:`collab_joint_force.core.plant`; this node only declares parameters,
converts messages and publishes.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Any, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
import yaml

from collab_joint_force import qos
from collab_joint_force.conversions import MessageError, float_array, sec_to_stamp
from collab_joint_force.core.environment import Disturbance, Surface
from collab_joint_force.core.plant import EFFORT_SOURCES, FlexibleJointPlant, PlantConfig
from collab_joint_force.core.plant import check_params as check_plant
from collab_joint_force.core.plant_config import torque_resolution
from collab_joint_force.core.profiles import Profile
from collab_joint_force.nodes.runtime import Throttle, diagnostic_array, run
from collab_joint_force.params import Config, NodeParameters, Param

TRUTH_FIELDS = ('q', 'qd', 'theta', 'tau_j', 'tau_m', 'tau_ext', 'contact_force',
                'penetration', 'in_contact', 'qe', 'kv', 'disturbance', 'q_cmd')
_PLANT_FIELDS = {f.name for f in dataclasses.fields(PlantConfig)}

SCHEMA = [
    Param('joint_names', ['joint1'], 'name of the simulated joint', read_only=True),
    Param('mode', 'wall', 'clock: wall = real time at rate; lockstep = simulated time, '
          'publishes /clock, steps when the command arrives', read_only=True,
          choices=('wall', 'lockstep')),
    Param('rate', 500.0, 'joint_states rate (the paper: T = 2 ms)', 'Hz', 10.0, 5000.0,
          read_only=True),
    Param('lockstep_timeout', 0.05, 'lockstep: wall time to wait for a command before '
          'stepping anyway', 's', 1e-4, 10.0),
    Param('paused', False, 'the plant does not advance: lockstep publishes nothing (start '
          'paused, unpause once every listener is connected); wall keeps publishing the '
          'frozen state'),
    Param('q0', 0.0, 'initial link angle (0 = horizontal)', 'rad', -math.pi, math.pi,
          read_only=True),
    Param('seed', 0, 'seed of the sensor noise', '', 0, 2 ** 31 - 1, read_only=True),
    Param('q_min', -math.pi, 'lowest accepted position command (clamped)', 'rad',
          -2 * math.pi, 2 * math.pi, read_only=True),
    Param('q_max', math.pi, 'highest accepted position command (clamped)', 'rad',
          -2 * math.pi, 2 * math.pi, read_only=True),
    Param('command_timeout', 0.1, 'a command older than this is reported stale (the servo '
          'keeps holding it)', 's', 1e-3, 60.0, read_only=True),
    Param('surface_position', 0.2, 'contact surface position qe', 'rad', -math.pi, math.pi),
    Param('surface_motion', '', 'profile added to surface_position, YAML flow, e.g. '
          '{type: sine, amplitude: 0.0087, freq_hz: 0.2} (empty = still)'),
    Param('surface_stiffness', 10000.0, 'surface stiffness at the link end (0 = no surface)',
          'N/m', 0.0, 1e8),
    Param('stiffness_schedule', '', 'profile of the stiffness overriding surface_stiffness, '
          'YAML flow, e.g. {type: paper_eq16} (empty = constant)'),
    Param('surface_damping', 0.0, 'surface damping at the link end', 'N s/m', 0.0, 1e4),
    Param('surface_side', 1, '+1: the surface lies toward +q, -1: toward -q', '', -1, 1),
    Param('disturbance', '', 'external torque profile on the link, YAML flow, e.g. '
          '{type: paper_eq15} (empty = none)'),
    Param('link_mass', 1.5, 'load at the link end (paper Table 1)', 'kg', 0.0, 50.0,
          read_only=True),
    Param('link_length', 0.25, 'link length (paper Table 1)', 'm', 0.01, 2.0, read_only=True),
    Param('effort_source', 'joint_torque', 'reported effort: joint_torque = K_t (theta - q) '
          'from the two encoders; motor_current = the motor torque (sensorless)',
          choices=EFFORT_SOURCES),
    Param('effort_noise_std', 0.01, 'torque measurement noise', 'Nm', 0.0, 10.0),
    Param('effort_bias', 0.0, 'torque measurement bias', 'Nm', -10.0, 10.0),
    Param('motor_encoder_bits', 17, 'motor encoder resolution (0 = exact)', 'bit', 0, 32),
    Param('link_encoder_bits', 21, 'link encoder resolution (0 = exact); with K_t = 1e4 Nm/rad '
          '19 bits resolve only 0.12 Nm of joint torque, 21 bits 0.03 Nm', 'bit', 0, 32),
    Param('servo_bandwidth_hz', 20.0, 'drive position servo bandwidth', 'Hz', 0.5, 70.0),
    Param('motor_coulomb', 0.5, 'motor-side Coulomb friction (link side)', 'Nm', 0.0, 20.0),
    Param('motor_viscous', 0.3, 'motor-side viscous friction (link side)', 'Nm s/rad', 0.0,
          20.0),
    Param('link_coulomb', 0.05, 'link-side Coulomb friction', 'Nm', 0.0, 20.0),
    Param('link_viscous', 0.02, 'link-side viscous friction', 'Nm s/rad', 0.0, 20.0),
]


def parse_profile(text: str, what: str) -> Optional[Profile]:
    """A profile from a YAML flow string ('' = none); ValueError names ``what``."""
    if not text.strip():
        return None
    try:
        spec = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f'{what}: not YAML: {exc}'.splitlines()[0]) from None
    try:
        return Profile.from_spec(spec)
    except (ValueError, TypeError) as exc:
        raise ValueError(f'{what}: {exc}') from None


def plant_config(cfg: Config) -> PlantConfig:
    """The plant part of a node configuration."""
    return PlantConfig(**{k: v for k, v in cfg.items() if k in _PLANT_FIELDS})


def environment(cfg: Config) -> tuple:
    """(Surface or None, Disturbance or None) from a node configuration; ValueError if bad."""
    motion = parse_profile(cfg['surface_motion'], 'surface_motion')
    schedule = parse_profile(cfg['stiffness_schedule'], 'stiffness_schedule')
    dist = parse_profile(cfg['disturbance'], 'disturbance')
    surface = None
    if schedule is not None or cfg['surface_stiffness'] > 0.0:
        if cfg['surface_side'] == 0:
            raise ValueError('surface_side must be +1 or -1, got 0')
        position: Any = cfg['surface_position']
        if motion is not None:
            position = {'type': 'sum', 'terms': [position, motion.spec]}
        surface = Surface(position=position,
                          stiffness=schedule if schedule is not None
                          else cfg['surface_stiffness'],
                          damping=cfg['surface_damping'], length=cfg['link_length'],
                          side=cfg['surface_side'])
    return surface, (Disturbance(dist) if dist is not None else None)


def validate(cfg: Config) -> List[str]:
    """Whole-configuration check: profiles parse, plant and contact are simulable."""
    reasons = []
    if cfg['q_min'] >= cfg['q_max']:
        reasons.append(f"q_min {cfg['q_min']:g} must be below q_max {cfg['q_max']:g} rad")
    if len(cfg['joint_names']) != 1:
        reasons.append('the simulated joint has exactly one joint name')
    try:
        surface, _ = environment(cfg)
    except ValueError as exc:
        return reasons + [str(exc)]
    return reasons + check_plant(plant_config(cfg), surface)


class SimBridge(Node):
    """The bridge node; ``node_kwargs`` go to rclpy's Node (context, parameter_overrides)."""

    def __init__(self, node_name: str = 'sim_bridge', **node_kwargs: Any) -> None:
        super().__init__(node_name, **node_kwargs)
        self.plant: Optional[FlexibleJointPlant] = None
        self.params = NodeParameters(self, SCHEMA, validate, self._apply)
        cfg = self.params.values
        self.params.declare_derived(
            'torque_resolution', torque_resolution(self.plant.config),
            'step of the reported effort at startup: one count of the coarser encoder across '
            'the transmission stiffness (joint_torque), 0 for the unquantized simulated '
            'motor current; give it to the observer (diagnostics: the current value)', 'Nm')
        self.period = 1.0 / cfg['rate']
        self.lockstep = cfg['mode'] == 'lockstep'
        self.q_cmd = cfg['q0']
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
        self._js.name = list(cfg['joint_names'])
        self._truth = JointState()
        self._truth.name = list(TRUTH_FIELDS)
        self._clock_msg = ClockMsg()
        self.js_pub = self.create_publisher(JointState, 'joint_states', qos.CONTROL_PUB)
        self.truth_pub = self.create_publisher(JointState, '~/ground_truth', qos.STATE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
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
        surface, disturbance = environment(cfg)
        if self.plant is None:
            self.plant = FlexibleJointPlant(plant_config(cfg), surface, disturbance,
                                            seed=cfg['seed'])
            self.plant.reset(cfg['q0'])
            return
        if set(changed) & _PLANT_FIELDS:
            self.plant.set_config(plant_config(cfg))
        self.plant.set_surface(surface)
        self.plant.set_disturbance(disturbance)

    # ---------------------------------------------------------------- stepping
    def _advance(self, dt: float) -> None:
        self.plant.step(dt, self.q_cmd)
        self.steps += 1

    def _publish_state(self, stamp_s: float) -> None:
        m = self.plant.measure()
        js = self._js
        sec_to_stamp(stamp_s, js.header.stamp)
        js.position = [m.position]
        js.velocity = [m.velocity]
        js.effort = [m.effort]
        if self.clock_pub is not None:
            self._clock_msg.clock = js.header.stamp
            self.clock_pub.publish(self._clock_msg)
        self.js_pub.publish(js)
        if not self.truth_pub.get_subscription_count():
            return   # nobody listens (volatile: nobody could later): 1 us, not 20
        g = self.plant.truth()
        self._truth.header.stamp = js.header.stamp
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
            q = float(float_array(msg, 1, 'position_command')[0])
        except MessageError as exc:
            self._reject(str(exc))
            return
        lo, hi = self.params['q_min'], self.params['q_max']
        if not lo <= q <= hi:
            self.clamped += 1
            self._reject(f'position_command {q:.6g} rad outside [{lo:.6g}, {hi:.6g}]: clamped')
            q = min(max(q, lo), hi)
        self.q_cmd = q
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
        values = {'steps': self.steps, 'sim_time': f'{self.plant.t:.4f}',
                  'commands': self.commands, 'rejected': self._bad.count,
                  'clamped': self.clamped, 'q_cmd': f'{self.q_cmd:.6f}',
                  'in_contact': g.in_contact, 'contact_force': f'{g.contact_force:.4f}',
                  'paused': self.params['paused'],
                  'effort_source': self.plant.config.effort_source,
                  'torque_resolution': f'{torque_resolution(self.plant.config):.4g}',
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
