"""The ``sim_bridge`` node's parameters: schema, whole-configuration check, the plant's
configuration and environment, and the layout of ``~/ground_truth``.

No rclpy: the node (:mod:`collab_joint_force.nodes.sim_bridge`), the sweep's offline loop and
the scenario loader all read the table here. The plant's parameters take their defaults from
:class:`~collab_joint_force.core.sim.plant_config.PlantConfig` (same names), so they are written
once, in the core.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, List, Optional

import yaml

from collab_joint_force.core.sim.environment import Disturbance, Surface
from collab_joint_force.core.sim.plant import EFFORT_SOURCES, PlantConfig
from collab_joint_force.core.sim.plant import check_params as check_plant
from collab_joint_force.core.sim.profiles import Profile
from collab_joint_force.params import Config, Param
from collab_joint_force.arm.panda import JOINT_NAMES as PANDA_JOINTS, JOINTS as PANDA_LIMITS
from collab_joint_force.arm.panda import panda_urdf, READY

#: the simulated robots (``robot``)
ROBOTS = ('single_joint', 'panda')
#: ``~/ground_truth`` of the arm: these per joint (``<joint>/<field>``), then ARM_TRUTH_GLOBAL
ARM_TRUTH_JOINT = ('q', 'qd', 'tau_j', 'tau_m', 'tau_ext', 'q_cmd')
ARM_TRUTH_GLOBAL = ('contact_force', 'penetration', 'surface_offset', 'kv', 'ee_x', 'ee_y',
                    'ee_z')

#: the named vector of ``~/ground_truth`` (``name`` = these, ``position`` = their values)
TRUTH_FIELDS = ('q', 'qd', 'theta', 'tau_j', 'tau_m', 'tau_ext', 'contact_force',
                'penetration', 'in_contact', 'qe', 'kv', 'disturbance', 'q_cmd')
PLANT_FIELDS = {f.name for f in dataclasses.fields(PlantConfig)}
_PLANT = PlantConfig()      # the plant's defaults: the defaults below

SCHEMA = [
    Param('joint_names', ['joint1'], 'name of the simulated joint (robot panda: its joints '
          "from the URDF, this left at ['joint1'] or equal to them)", read_only=True),
    Param('robot', 'single_joint', "what is simulated: the paper's joint, or the Panda, 7 "
          'joints from its URDF, each the flexible joint, a contact plane under the flange',
          read_only=True, choices=ROBOTS),
    Param('command_joints', [''], "the joints position_command carries, in its order (['']: "
          'every joint the bridge publishes); the others keep their command, the initial '
          "posture (as ros2_control's forward_position_controller commands its joints "
          'only): robot panda with a single-joint impedance_controller on one of its joints',
          read_only=True),
    Param('arm_q0', list(READY), 'robot panda: initial joint angles (the ready posture)',
          'rad', -math.pi, math.pi, read_only=True),
    Param('arm_payload', 0.0, 'robot panda: a point mass 5 cm beyond the flange that the '
          'observer is not told about', 'kg', 0.0, 20.0, read_only=True),
    Param('arm_mass_error', 0.0, "robot panda: the simulated links' masses and inertias are "
          "the URDF's times 1 + this (the model error of a real arm)", '', -0.5, 0.5,
          read_only=True),
    Param('ee_surface_offset', 0.002, 'robot panda: the horizontal contact plane lies this far '
          'below the flange at arm_q0 (surface_stiffness, _damping apply; surface_motion is '
          'in m along its upward normal)', 'm', -1.0, 1.0),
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
    Param('link_mass', _PLANT.link_mass, 'load at the link end (paper Table 1)', 'kg', 0.0,
          50.0, read_only=True),
    Param('link_length', _PLANT.link_length, 'link length (paper Table 1)', 'm', 0.01, 2.0,
          read_only=True),
    Param('effort_source', _PLANT.effort_source, 'reported effort: joint_torque = K_t '
          '(theta - q) from the two encoders; motor_current = the motor torque (sensorless)',
          choices=EFFORT_SOURCES),
    Param('effort_noise_std', _PLANT.effort_noise_std, 'torque measurement noise', 'Nm', 0.0,
          10.0),
    Param('effort_bias', _PLANT.effort_bias, 'torque measurement bias', 'Nm', -10.0, 10.0),
    Param('motor_encoder_bits', _PLANT.motor_encoder_bits, 'motor encoder resolution '
          '(0 = exact)', 'bit', 0, 32),
    Param('link_encoder_bits', _PLANT.link_encoder_bits, 'link encoder resolution (0 = exact); '
          'with K_t = 1e4 Nm/rad 19 bits resolve only 0.12 Nm of joint torque, 21 bits '
          '0.03 Nm', 'bit', 0, 32),
    Param('servo_bandwidth_hz', _PLANT.servo_bandwidth_hz, 'drive position servo bandwidth',
          'Hz', 0.5, 70.0),
    Param('motor_coulomb', _PLANT.motor_coulomb, 'motor-side Coulomb friction (link side)',
          'Nm', 0.0, 20.0),
    Param('motor_viscous', _PLANT.motor_viscous, 'motor-side viscous friction (link side)',
          'Nm s/rad', 0.0, 20.0),
    Param('link_coulomb', _PLANT.link_coulomb, 'link-side Coulomb friction', 'Nm', 0.0, 20.0),
    Param('link_viscous', _PLANT.link_viscous, 'link-side viscous friction', 'Nm s/rad', 0.0,
          20.0),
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
    return PlantConfig(**{k: v for k, v in cfg.items() if k in PLANT_FIELDS})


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


def arm_surface(cfg: Config, plant_ee_z: float, ee_xy: Any) -> Any:
    """The arm's contact plane (``PlaneSurface``) or None (``surface_stiffness`` 0)."""
    from collab_joint_force.arm.plant import PlaneSurface
    motion = parse_profile(cfg['surface_motion'], 'surface_motion')
    schedule = parse_profile(cfg['stiffness_schedule'], 'stiffness_schedule')
    if schedule is None and cfg['surface_stiffness'] <= 0.0:
        return None
    return PlaneSurface(point=(float(ee_xy[0]), float(ee_xy[1]),
                               plant_ee_z - cfg['ee_surface_offset']),
                        stiffness=schedule.spec if schedule is not None
                        else cfg['surface_stiffness'],
                        damping=cfg['surface_damping'],
                        motion=motion.spec if motion is not None else 0.0)


def arm_plant(cfg: Config) -> Any:
    """The simulated arm of ``robot: panda`` (:class:`~collab_joint_force.arm.plant.ArmPlant`:
    its own URDF with ``arm_mass_error`` and ``arm_payload``, the plane under its flange)."""
    from collab_joint_force.arm.plant import ArmPlant
    from collab_joint_force.arm.urdf import UrdfModel
    urdf = panda_urdf(mass_scale=[1.0 + cfg['arm_mass_error']] * len(PANDA_JOINTS),
                      payload=cfg['arm_payload'])
    x, _ = UrdfModel(urdf).ee_pose(cfg['arm_q0'])
    return ArmPlant(urdf, cfg['arm_q0'], plant_config(cfg), arm_surface(cfg, x[2], x[:2]),
                    seed=cfg['seed'])


def joint_names(cfg: Config) -> List[str]:
    """The joints the bridge publishes."""
    return list(PANDA_JOINTS) if cfg['robot'] == 'panda' else list(cfg['joint_names'])


def command_index(cfg: Config) -> List[int]:
    """The published joints' indices of ``position_command``'s entries, in its order."""
    names = joint_names(cfg)
    given = [j for j in cfg['command_joints'] if j]
    return [names.index(j) for j in given] if given else list(range(len(names)))


def _command_reasons(cfg: Config) -> List[str]:
    names = joint_names(cfg)
    given = [j for j in cfg['command_joints'] if j]
    bad = [j for j in given if j not in names]
    if bad:
        return [f'command_joints {bad} are not joints the bridge publishes ({names})']
    if len(set(given)) != len(given):
        return [f'command_joints {given} names a joint twice']
    return []


def _arm_reasons(cfg: Config) -> List[str]:
    reasons = []
    if cfg['joint_names'] not in (['joint1'], list(PANDA_JOINTS)):
        reasons.append(f'robot panda publishes its own joints {list(PANDA_JOINTS)}: leave '
                       f"joint_names at ['joint1'] or give those, got {cfg['joint_names']}")
    n_q0 = len(cfg['arm_q0'])
    if n_q0 != len(PANDA_JOINTS):
        reasons.append(f'arm_q0 needs {len(PANDA_JOINTS)} angles, got {n_q0}')
    else:
        for (name, _xyz, _rpy, lo, hi, _eff, _vel), q in zip(PANDA_LIMITS, cfg['arm_q0']):
            if not lo <= q <= hi:
                reasons.append(f'arm_q0: {name} = {q:g} rad is outside its limits '
                               f'[{lo:g}, {hi:g}] rad')
    try:
        parse_profile(cfg['surface_motion'], 'surface_motion')
        parse_profile(cfg['stiffness_schedule'], 'stiffness_schedule')
    except ValueError as exc:
        reasons.append(str(exc))
    return reasons


def validate(cfg: Config) -> List[str]:
    """Whole-configuration check: profiles parse, plant and contact are simulable."""
    reasons = []
    if cfg['q_min'] >= cfg['q_max']:
        reasons.append(f"q_min {cfg['q_min']:g} must be below q_max {cfg['q_max']:g} rad")
    reasons += _command_reasons(cfg)
    if cfg['robot'] == 'panda':
        return reasons + _arm_reasons(cfg)
    if len(cfg['joint_names']) != 1:
        reasons.append('the simulated joint has exactly one joint name')
    try:
        surface, _ = environment(cfg)
    except ValueError as exc:
        return reasons + [str(exc)]
    return reasons + check_plant(plant_config(cfg), surface)
