"""The ``drive_bridge`` node's parameters: schema, whole-configuration check and the bus
configuration (:class:`~collab_joint_force.drive.master.MasterConfig`) they make.

No rclpy: the node (:mod:`collab_joint_force.nodes.drive_bridge`) and ``tools/gen_config.py``
read the table here. The bus settings take their defaults from the master's
:class:`~collab_joint_force.drive.master.MasterConfig`, the per-joint ones from
:class:`~collab_joint_force.drive.cia402.Scaling` and ``Envelope`` (written once, there).
"""

from __future__ import annotations

import math
from typing import Any, List

from collab_joint_force.drive.cia402 import Envelope, Scaling
from collab_joint_force.drive.bringup import interpolation_period
from collab_joint_force.drive.master import EFFORT_SOURCES, MasterConfig
from collab_joint_force.drive.sim_drive import EDS
from collab_joint_force.params import Config, Param

#: parameters given once for every joint or once per joint
PER_JOINT = ('motor_cpr', 'link_cpr', 'gear_ratio', 'rated_torque', 'polarity', 'motor_offset',
             'link_offset', 'transmission_stiffness', 'q_min', 'q_max')

_MASTER, _SCALING, _ENVELOPE = MasterConfig(), Scaling(), Envelope()

SCHEMA = [
    Param('joint_names', ['joint1'], 'one name per drive, in node_ids order', read_only=True),
    Param('interface', 'socketcan', 'python-can interface: socketcan on a robot; virtual, '
          'udp_multicast for tests', read_only=True),
    Param('channel', _MASTER.channel, 'python-can channel (can0; a name for virtual; a multicast '
          'group for udp_multicast)', read_only=True),
    Param('bitrate', _MASTER.bitrate, 'CAN bit rate (SocketCAN: set by ip link)', 'bit/s', 10000,
          1000000, read_only=True),
    Param('node_ids', list(_MASTER.node_ids), 'CANopen node id of each joint drive', '', 1, 127,
          read_only=True),
    Param('eds', '', "the drives' EDS/DCF file ('' = the package's simulated drive)",
          read_only=True),
    Param('sync_period', _MASTER.sync_period, 'SYNC period, also written to 0x60C2 (the '
          'paper: 2 ms)', 's', 2.5e-4, 0.1, read_only=True),
    Param('heartbeat_period', _MASTER.heartbeat_period, 'producer heartbeat time written to '
          '0x1017', 's', 0.001, 10.0, read_only=True),
    Param('heartbeat_timeout', _MASTER.heartbeat_timeout, 'no heartbeat for this long: the joint '
          'is lost', 's', 0.002, 60.0, read_only=True),
    Param('sdo_timeout', _MASTER.sdo_timeout, 'SDO response timeout at bring-up', 's', 0.01, 10.0,
          read_only=True),
    # per joint: one value for every joint, or one per joint in node_ids order
    Param('motor_cpr', [_SCALING.motor_cpr], 'motor encoder increments per motor revolution '
          '(position units of 0x6064, 0x607A), per joint', '', 1, 2 ** 31 - 1, read_only=True),
    Param('link_cpr', [_SCALING.link_cpr], 'link encoder increments per revolution (0x60E4:1), '
          'per joint', '', 1, 2 ** 31 - 1, read_only=True),
    Param('gear_ratio', [_SCALING.gear_ratio], 'gear ratio N (motor turns per link turn), per '
          'joint', '', 1e-3, 1e4, read_only=True),
    Param('rated_torque', [_SCALING.rated_torque], 'rated motor torque 0x6076 (0x6077 is in '
          '1/1000 of it), per joint', 'Nm', 1e-6, 1e4, read_only=True),
    Param('polarity', [_SCALING.polarity], '+1, or -1 when the drive counts the other way, per '
          'joint', '', -1, 1, read_only=True),
    Param('motor_offset', [_SCALING.motor_offset], 'motor increments at link angle 0, per joint',
          '', -2 ** 31, 2 ** 31 - 1, read_only=True),
    Param('link_offset', [_SCALING.link_offset], 'link increments at link angle 0, per joint', '',
          -2 ** 31, 2 ** 31 - 1, read_only=True),
    Param('transmission_stiffness', [_SCALING.transmission_stiffness], 'K_t of the dual_encoder '
          'joint torque, per joint', 'Nm/rad', 1.0, 1e8, read_only=True),
    Param('effort_source', _MASTER.effort_source, 'effort: dual_encoder = K_t (theta / N - q); '
          'torque_actual = 0x6077 scaled', read_only=True, choices=EFFORT_SOURCES),
    Param('q_min', [_ENVELOPE.q_min], 'lowest target position (envelope), per joint', 'rad',
          -2 * math.pi, 2 * math.pi, read_only=True),
    Param('q_max', [_ENVELOPE.q_max], 'highest target position (envelope), per joint', 'rad',
          -2 * math.pi, 2 * math.pi, read_only=True),
    Param('max_step', _ENVELOPE.max_step, 'largest target change per SYNC (envelope; 1 rad/s at '
          '2 ms)', 'rad', 1e-6, 0.1, read_only=True),
    Param('command_timeout', _MASTER.command_timeout, 'no command for this long: hold the '
          'position and say so', 's', 1e-3, 60.0, read_only=True),
]


def per_joint(cfg: Config, name: str, n: int) -> List[Any]:
    """``cfg[name]`` as one value per joint (a single value serves every joint)."""
    values = list(cfg[name])
    return values * n if len(values) == 1 else values


def validate(cfg: Config) -> List[str]:
    """Whole-configuration check (element types and ranges are the schema's)."""
    reasons = []
    ids = list(cfg['node_ids'])
    n = len(ids)
    if not ids:
        reasons.append('node_ids must name at least one drive')
    elif len(set(ids)) != n:
        reasons.append(f'node_ids repeat an id: {ids}')
    if len(cfg['joint_names']) != n:
        reasons.append(f"joint_names ({len(cfg['joint_names'])}) and node_ids ({n}) "
                       'must have one entry per joint')
    for name in PER_JOINT:
        if len(cfg[name]) not in (1, n):
            reasons.append(f'{name} has {len(cfg[name])} values: give 1 (every joint) or '
                           f'{n} (one per joint)')
    if reasons:
        return reasons
    if 0 in cfg['polarity']:
        reasons.append(f"polarity must be +1 or -1, got {list(cfg['polarity'])}")
    for i, (lo, hi) in enumerate(zip(per_joint(cfg, 'q_min', n), per_joint(cfg, 'q_max', n))):
        if lo >= hi:
            reasons.append(f'q_min {lo:g} must be below q_max {hi:g} rad (joint {i + 1})')
    try:
        interpolation_period(cfg['sync_period'])
    except ValueError as exc:
        reasons.append(str(exc))
    if cfg['heartbeat_timeout'] <= cfg['heartbeat_period']:
        reasons.append('heartbeat_timeout must exceed heartbeat_period')
    return reasons


def master_config(cfg: Config) -> MasterConfig:
    """The bus side of a node configuration."""
    n = len(cfg['node_ids'])
    v = {name: per_joint(cfg, name, n) for name in PER_JOINT}
    scalings = [Scaling(v['motor_cpr'][i], v['link_cpr'][i], v['gear_ratio'][i],
                        v['rated_torque'][i], v['polarity'][i], v['motor_offset'][i],
                        v['link_offset'][i], v['transmission_stiffness'][i]) for i in range(n)]
    envelopes = [Envelope(v['q_min'][i], v['q_max'][i], cfg['max_step']) for i in range(n)]
    return MasterConfig(cfg['interface'], cfg['channel'], cfg['bitrate'],
                        tuple(cfg['node_ids']), cfg['eds'] or EDS, cfg['sync_period'],
                        cfg['heartbeat_period'], cfg['heartbeat_timeout'], cfg['sdo_timeout'],
                        scalings, envelopes, cfg['command_timeout'], cfg['effort_source'])
