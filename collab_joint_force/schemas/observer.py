"""The ``observer`` node's parameters: schema, whole-configuration check and the core's
configuration (model, observer, contact detector, identification), and :func:`build_cycle`,
the one place that builds the observer's per-sample cycle from a validated configuration.

No rclpy: the node (:mod:`collab_joint_force.nodes.observer`), the offline replay
(:mod:`collab_joint_force.replay.observer_stage`), the sweep and the scenario loader all read the
table here. Each parameter the core reads takes its default from the core's dataclass
(``SingleJoint``, ``ObserverParams``, ``ContactParams``, ``IdentifyParams``,
``ModelErrorParams``), so the defaults are written once, in the core.
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence

import numpy as np

from collab_joint_force.core.observer.collision import (CollisionDetector, CollisionResult,
                                                        DEFAULT_DRIFT, DEFAULT_TIMEOUT)
from collab_joint_force.core.observer.contact import check_contact_params, ContactParams
from collab_joint_force.core.dynamics import RigidBodyModel, SingleJoint, TwoLinkPlanar
from collab_joint_force.core.observer.identification import check_identify_params, IdentifyParams
from collab_joint_force.core.observer.cycle import ObserverCycle
from collab_joint_force.core.observer.momentum import check_gains, MomentumObserver, ObserverParams
from collab_joint_force.core.observer.limits import (bias_reasons, ObserverDynamics,
                                                     resolution_reasons)
from collab_joint_force.core.observer.payload import ModelErrorParams, PayloadIdentifier
from collab_joint_force.arm.errors import UrdfError
from collab_joint_force.params import Config, Param

_JOINT, _OBS, _CONTACT = SingleJoint(), ObserverParams(), ContactParams()
_IDENT, _MODEL_ERROR = IdentifyParams(), ModelErrorParams()

SCHEMA = [
    Param('joint_names', ['joint1'], 'joints to observe, matched by name', read_only=True),
    Param('model', 'single_joint', 'rigid-body model of the links (urdf: any serial arm, '
          'from robot_description or urdf_path)', read_only=True,
          choices=('single_joint', 'two_link', 'urdf')),
    Param('robot_description', '', 'URDF text of the arm (model urdf: the string '
          'robot_state_publisher takes)', read_only=True),
    Param('urdf_path', '', 'URDF file of the arm (model urdf, read when robot_description is '
          'empty)', read_only=True),
    Param('ee_frame', '', "end-effector frame of the URDF (model urdf; empty: the URDF's "
          'last link)', read_only=True),
    Param('ee_payload_mass', 0.0, 'payload carried beyond the last joint (model urdf; '
          '~/identify sets it)', 'kg', 0.0, 100.0),
    Param('ee_payload_com', [0.0, 0.0, 0.0], "the payload's centre of mass in the last "
          "joint's frame (model urdf; ~/identify sets it)", 'm'),
    Param('load_mass', _JOINT.mass, 'load at the link end (single_joint; ~/identify sets it)',
          'kg', 0.0, 100.0),
    Param('link_length', _JOINT.length, 'link length (single_joint)', 'm', 0.01, 5.0,
          read_only=True),
    Param('inertia_extra', _JOINT.inertia_extra, 'link inertia beside the point load (plus '
          'reflected motor inertia when effort is motor torque)', 'kg m^2', 0.0, 100.0,
          read_only=True),
    Param('order', _OBS.order, 'observer order: 2 = paper eqs. 5-7, 1 = De Luca first order',
          '', 1, 2),
    Param('Ka', _OBS.Ka, 'second-order gain: wn = sqrt(Ka)', '1/s^2', 1e-3, 1e7),
    Param('Kb', _OBS.Kb, 'second-order damping gain: zeta = Kb sqrt(Ka) / 2', 's', 1e-6, 10.0),
    Param('K1', _OBS.K1, 'first-order gain (bandwidth)', '1/s', 1e-3, 1e4),
    Param('collision_threshold', _CONTACT.threshold, 'contact when |estimate| exceeds this, '
          'collision when |estimate - expected_torque| does (one-sided in contact)', 'Nm',
          1e-4, 1e3),
    Param('release_ratio', _CONTACT.release_ratio, 'contact released below this fraction of '
          'the threshold', '', 0.01, 1.0),
    Param('min_duration', _CONTACT.min_duration, 'time above threshold before contact is '
          'flagged', 's', 0.0, 1.0),
    Param('friction_compensation', True, 'subtract the friction model from the estimate'),
    Param('friction_coulomb', _OBS.friction_fc, 'Coulomb friction of the model', 'Nm', 0.0,
          100.0),
    Param('friction_viscous', _OBS.friction_fv, 'viscous friction of the model', 'Nm s/rad',
          0.0, 100.0),
    Param('friction_v_eps', _OBS.friction_v_eps, 'velocity of the smooth sign '
          'tanh(v / v_eps)', 'rad/s', 1e-6, 10.0),
    Param('bias_time_constant', _OBS.bias_time_constant, 're-zero the estimate with this time '
          'constant while no contact is flagged (0 = off); refused when it would hide a '
          'bias_contact_rate ramp', 's', 0.0, 1e4),
    Param('bias_contact_rate', 5.0, 'slowest contact build-up the bias re-zero must not hide '
          '(the 5 Nm/s ramp of paper eq. 15)', 'Nm/s', 1e-3, 1e4),
    Param('bias_max_delay', 0.015, 'most the bias re-zero may delay the detection of a '
          'bias_contact_rate ramp', 's', 1e-4, 1.0),
    Param('torque_resolution', 0.0, 'step of the effort reading; the bridges also state '
          'theirs on the torque_resolution topic, and the larger of the two counts: '
          "collision_threshold must be at least 2 x it (0 = take the bridge's)", 'Nm',
          0.0, 100.0),
    Param('use_bridge_resolution', True, "take the bridge's torque_resolution topic into the "
          'resolution check (false: only the torque_resolution parameter counts, to measure '
          'what quantization does)'),
    Param('identify_window', _IDENT.window, 'free motion kept for ~/identify', 's', 0.5, 60.0),
    Param('identify_min_time', _IDENT.min_time, '~/identify needs this much motion in the '
          'window', 's', 0.1, 60.0),
    Param('identify_min_range', _IDENT.min_range, '... over this range on every joint, in both '
          'directions (also the motion a held flag needs before it is fitted)', 'rad', 1e-3,
          6.3),
    Param('identify_continuous', False, 'adapt load_mass and friction continuously while no '
          'contact is flagged (or a held flag fits the model error)'),
    Param('identify_time_constant', _IDENT.time_constant, 'memory of the continuous '
          'adaptation', 's', 1.0, 1e4),
    Param('model_error_hold', _MODEL_ERROR.hold_s, 'a contact flag held this long in motion is '
          'fitted against the model (diagnostics report a model error)', 's', 0.1, 60.0),
    Param('expected_period', _OBS.dt_nominal, 'nominal joint_states period, for the gain '
          'checks', 's', 1e-5, 1.0, read_only=True),
    Param('max_gap', _OBS.max_gap, 'a longer gap between stamps resets the observer', 's',
          1e-4, 10.0),
    Param('contact_rate', 10.0, 'steady publishing rate of the contact flag (and of the '
          'collision state while one is active)', 'Hz', 0.1, 1000.0, read_only=True),
    Param('expected_timeout', DEFAULT_TIMEOUT, 'an expected_torque this far (stamp time) behind '
          'the joint state is stale: the collision residual falls back to the estimate itself',
          's', 1e-4, 10.0),
    Param('collision_drift_rate', DEFAULT_DRIFT, 'along an intended contact, a residual building '
          'up slower than this is followed as the surface (moving, stiffening), faster is a '
          'collision (0 = off)', 'Nm/s', 0.0, 1e4),
]


def urdf_text(cfg: Config) -> str:
    """The URDF of ``model: urdf``: ``robot_description``, else the file ``urdf_path``
    (:class:`UrdfError` naming the parameter when there is neither or the file is unreadable)."""
    if cfg['robot_description']:
        return cfg['robot_description']
    path = cfg['urdf_path']
    if not path:
        raise UrdfError('model urdf needs robot_description or urdf_path')
    try:
        with open(path, encoding='utf-8') as f:
            return f.read()
    except OSError as exc:
        raise UrdfError(f'urdf_path {path}: {exc.strerror or exc}') from None


def build_model(cfg: Config) -> RigidBodyModel:
    """The rigid-body model named by ``cfg['model']``."""
    if cfg['model'] == 'two_link':
        return TwoLinkPlanar()
    if cfg['model'] == 'urdf':
        from collab_joint_force.arm.urdf import UrdfModel
        arm = UrdfModel(urdf_text(cfg), cfg['joint_names'], cfg['ee_frame'] or None)
        if cfg['ee_payload_mass'] > 0.0:
            return arm.with_payload(cfg['ee_payload_mass'], cfg['ee_payload_com'])
        return arm
    return SingleJoint(mass=cfg['load_mass'], length=cfg['link_length'],
                       inertia_extra=cfg['inertia_extra'])


def observer_params(cfg: Config) -> ObserverParams:
    """Core observer parameters from a node configuration."""
    comp = cfg['friction_compensation']
    return ObserverParams(order=cfg['order'], Ka=cfg['Ka'], Kb=cfg['Kb'], K1=cfg['K1'],
                          dt_nominal=cfg['expected_period'], max_gap=cfg['max_gap'],
                          friction_fc=cfg['friction_coulomb'] if comp else 0.0,
                          friction_fv=cfg['friction_viscous'] if comp else 0.0,
                          friction_v_eps=cfg['friction_v_eps'],
                          bias_time_constant=cfg['bias_time_constant'])


def contact_params(cfg: Config) -> ContactParams:
    """Core detector parameters from a node configuration."""
    return ContactParams(threshold=cfg['collision_threshold'],
                         release_ratio=cfg['release_ratio'], min_duration=cfg['min_duration'])


def identify_params(cfg: Config) -> IdentifyParams:
    """Core identification settings from a node configuration."""
    return IdentifyParams(window=cfg['identify_window'], min_time=cfg['identify_min_time'],
                          min_range=cfg['identify_min_range'],
                          time_constant=cfg['identify_time_constant'])


def monitor_params(cfg: Config) -> ModelErrorParams:
    """Core model-error check settings from a node configuration."""
    return ModelErrorParams(hold_s=cfg['model_error_hold'], min_range=cfg['identify_min_range'])


#: the identified parameters, in the identifier's order (shared friction)
IDENTIFIED = ('load_mass', 'friction_coulomb', 'friction_viscous')


def identified_values(cfg: Config) -> np.ndarray:
    """The identified parameters' current values (:data:`IDENTIFIED` order)."""
    return np.array([float(cfg[n]) for n in IDENTIFIED])


#: the parameters ``~/identify`` sets on an arm (model urdf: arm.payload.PayloadWindow)
IDENTIFIED_ARM = ('ee_payload_mass', 'ee_payload_com')


def identify_unavailable(cfg: Config) -> str:
    """Why the node cannot identify with this configuration ('' when it can)."""
    if cfg['model'] not in ('single_joint', 'urdf'):
        return ('identification in the node needs model single_joint or urdf (the core also '
                f"fits two_link), got {cfg['model']}")
    return ''


def payload_identifier(cfg: Config, model: RigidBodyModel) -> Optional[PayloadIdentifier]:
    """The identification beside the observer (None when :func:`identify_unavailable`, and on
    an arm, whose payload the node fits apart: :data:`IDENTIFIED_ARM`)."""
    if identify_unavailable(cfg) or cfg['model'] != 'single_joint':
        return None
    ident = PayloadIdentifier(model, identified_values(cfg), [cfg['Ka']], [cfg['Kb']],
                              cfg['friction_v_eps'], cfg['max_gap'], identify_params(cfg),
                              monitor_params(cfg))
    ident.set_continuous(cfg['identify_continuous'])
    return ident


def build_cycle(cfg: Config, identify: bool = False) -> ObserverCycle:
    """The observer's per-sample cycle from a validated configuration: one model, the
    observer, the collision detector (``expected_timeout``, ``collision_drift_rate``) and,
    with ``identify``, the payload identification (the node's; the offline paths run
    without it)."""
    model = build_model(cfg)
    contact = contact_params(cfg)
    observer = MomentumObserver(model, observer_params(cfg), contact)
    collision = CollisionDetector(len(cfg['joint_names']), contact, cfg['expected_timeout'],
                                  cfg['collision_drift_rate'])
    return ObserverCycle(observer, collision, payload_identifier(cfg, model) if identify
                         else None)


#: per-joint fields of the observer's ``collision`` message (a named JointState), in order
COLLISION_FIELDS = ('active', 'residual', 'threshold', 'expected')


#: the ``collision`` message's last entry on more than one joint: the link the collision in
#: progress is on (1-based along the chain, the link ``joint_names[i - 1]`` moves; 0: none),
#: core.observer.localize.LinkLocalizer
LINK_ENTRY = 'collision/link'


def collision_names(joints: Sequence[str]) -> List[str]:
    """The ``collision`` message's names for ``joints``: ``<joint>/<field>``, then
    :data:`LINK_ENTRY` on more than one joint."""
    return [f'{j}/{f}' for j in joints for f in COLLISION_FIELDS] + (
        [LINK_ENTRY] if len(joints) > 1 else [])


def collision_values(res: CollisionResult, threshold: np.ndarray, link: int = 0) -> List[float]:
    """The ``collision`` message's values, joint-major in :data:`COLLISION_FIELDS` order,
    then ``link`` on more than one joint."""
    values = np.column_stack((res.active.astype(float), res.residual, threshold,
                              res.expected)).ravel().tolist()
    return values + [float(link)] if len(threshold) > 1 else values


def thresholds(params: ContactParams, n: int) -> np.ndarray:
    """The per-joint collision thresholds the ``collision`` message carries, (n,) [Nm]."""
    return np.broadcast_to(np.asarray(params.threshold, dtype=float), (n,)).copy()


#: where the resolution check's value comes from when the bridge's is the coarser one
BRIDGE_RESOLUTION = "the bridge's, on its torque_resolution topic"


def validate(cfg: Config, bridge_resolution: float = 0.0) -> List[str]:
    """Whole-configuration check: the core's gain region and detector limits.

    ``bridge_resolution`` [Nm]: the effort's step the bridge states (``torque_resolution``
    topic; 0 = none yet); the resolution check takes the larger of it and the
    ``torque_resolution`` parameter."""
    reasons = check_gains(cfg['Ka'], cfg['Kb'], cfg['K1'], cfg['order'], cfg['expected_period'])
    reasons += check_contact_params(contact_params(cfg))
    if cfg['model'] == 'two_link' and len(cfg['joint_names']) != 2:
        reasons.append('model two_link needs exactly 2 joint_names')
    if cfg['model'] == 'single_joint' and len(cfg['joint_names']) != 1:
        reasons.append('model single_joint needs exactly 1 joint_names entry')
    if cfg['model'] == 'urdf':
        com = cfg['ee_payload_com']
        if len(com) != 3 or not all(math.isfinite(float(c)) for c in com):
            reasons.append(f'ee_payload_com must be 3 finite values [m], got {list(com)}')
        else:
            try:
                build_model(cfg)
            except UrdfError as exc:
                reasons.append(str(exc))
    if not reasons:      # the bias check runs the observer: only with valid gains
        reasons += bias_reasons(cfg['bias_time_constant'], cfg['collision_threshold'],
                                cfg['bias_contact_rate'], cfg['bias_max_delay'],
                                ObserverDynamics(cfg['order'], cfg['Ka'], cfg['Kb'], cfg['K1'],
                                                 cfg['expected_period']))
    own = cfg['torque_resolution']
    reasons += resolution_reasons(cfg['collision_threshold'], max(own, bridge_resolution),
                                  'torque_resolution' if own >= bridge_resolution
                                  else BRIDGE_RESOLUTION)
    reasons += check_identify_params(identify_params(cfg))
    return reasons
