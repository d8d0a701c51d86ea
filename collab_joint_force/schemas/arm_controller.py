"""The ``arm_controller`` node's parameters: the end-effector force law of an n-joint arm
(issue 26, item 3).

The law is the ``impedance_controller``'s, run on the flange's virtual joint
(:mod:`collab_joint_force.arm.force_cycle`), so its parameters are that node's, read from its
table (:mod:`.impedance_controller`; one source): ``Ka`` ... ``collision_reaction``,
``force_max`` and the envelope are the virtual joint's, whose torque is the normal force times
``link_length`` (the lever, 0.25 m: 10 N at the flange is 2.5 Nm to the law) and whose angle is
the flange's distance along the pressing direction over ``link_length``. The arm's own
parameters: the joints (``joint_names``, default the Panda's), the URDF (``robot_description``
or ``urdf_path``, ``ee_frame``: the observer's table's entries; neither: the package's Panda)
and ``surface_normal``.

The inputs are those of the joint controller (:func:`inputs`: the same decoder) except
``desired_force`` (one value, the normal force [N]) and ``reference_position`` (one value, the
flange's distance along the pressing direction from its pose at start [m]).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, List, Mapping, Optional

import numpy as np

from collab_joint_force.arm.errors import UrdfError
from collab_joint_force.arm.force_cycle import ArmForceCycle, ArmPublish
from collab_joint_force.arm.panda import JOINT_NAMES, panda_urdf
from collab_joint_force.core.law.config import SURFACE_SIDE
from collab_joint_force.core.law.controller import ImpedanceController
from collab_joint_force.params import Config, Param

from . import impedance_controller as ic
from . import observer as ob

#: the observer's entries naming the arm's URDF (one source for the URDF's parameters)
_URDF_PARAMS = ('robot_description', 'urdf_path', 'ee_frame')
#: the joint controller's entries the virtual joint does not have (it presses toward +theta)
_NOT_VIRTUAL = ('joint_names', 'surface_side')

SCHEMA = [
    Param('joint_names', list(JOINT_NAMES), "the arm's joints, matched by name, in the URDF's "
          'order', read_only=True),
    *[p if p.name != 'urdf_path' else dataclasses.replace(
        p, description=p.description + "; both empty: the package's Panda (arm.panda)")
      for p in ob.SCHEMA if p.name in _URDF_PARAMS],
    Param('surface_normal', [0.0, 0.0, 1.0], "the surface's outward normal in the URDF's base "
          'frame: the flange presses against it', '', read_only=True),
    *[p for p in ic.SCHEMA if p.name not in _NOT_VIRTUAL],
]

#: the name of the virtual joint in ``~/status`` and ``~/environment`` (``normal/<field>``)
VIRTUAL_JOINT = 'normal'


class _VirtualParams(Mapping):
    """The node's parameters as the virtual joint's ``ControlCycle`` reads them (at use):
    ``surface_side`` is +1, the pressing direction."""

    def __init__(self, params: Mapping[str, Any]) -> None:
        self._p = params

    def __getitem__(self, key: str) -> Any:
        return SURFACE_SIDE if key == 'surface_side' else self._p[key]

    def __iter__(self) -> Any:
        return iter(self._p)

    def __len__(self) -> int:
        return len(self._p)


def _virtual(cfg: Config) -> Config:
    """The joint controller's configuration of the virtual joint."""
    return {**cfg, 'joint_names': [VIRTUAL_JOINT], 'surface_side': SURFACE_SIDE}


def build_model(cfg: Config) -> Any:
    """The arm's :class:`~collab_joint_force.arm.urdf.UrdfModel` (``UrdfError`` naming the
    parameter when the URDF is unreadable or unusable); without ``robot_description`` and
    ``urdf_path`` the package's Panda (the simulated arm's, ``sim_bridge`` ``robot: panda``)."""
    from collab_joint_force.arm.urdf import UrdfModel
    text = (panda_urdf() if not (cfg['robot_description'] or cfg['urdf_path'])
            else ob.urdf_text(cfg))
    return UrdfModel(text, cfg['joint_names'], cfg['ee_frame'] or None)


def build_controller(cfg: Config) -> ImpedanceController:
    """The law of the virtual joint."""
    return ic.build_controller(_virtual(cfg))


def law_config(cfg: Config) -> Any:
    """The core's configuration (the joint controller's rule)."""
    return ic.law_config(_virtual(cfg))


def validate(cfg: Config) -> List[str]:
    """The joint controller's whole-configuration check on the virtual joint, the surface
    normal and the URDF (loaded: the joints must be its movable ones)."""
    reasons = ic.validate(_virtual(cfg))
    normal = np.asarray(cfg['surface_normal'], dtype=float)
    if normal.shape != (3,) or not np.isfinite(normal).all() or np.linalg.norm(normal) < 1e-6:
        reasons.append('surface_normal must be 3 finite values, not all 0, got '
                       f"{list(cfg['surface_normal'])}")
    try:
        build_model(cfg)
    except UrdfError as exc:
        reasons.append(str(exc))
    return reasons


def build_cycle(cfg: Config, params: Mapping[str, Any], core: ImpedanceController,
                now: Callable[[], float], publish: ArmPublish,
                reject: Callable[[str], None], transition: Callable[[str, str], None],
                posture: Optional[List[float]] = None) -> ArmForceCycle:
    """The arm's cycle of a (validated) configuration; ``params`` read at use (the node's
    ``NodeParameters`` or a mapping), ``posture`` the reference pose (None: the first joint
    state's)."""
    return ArmForceCycle(build_model(cfg), core, _VirtualParams(params),
                         ic.reaction_config(cfg), now, publish, reject, transition,
                         normal=cfg['surface_normal'], posture=posture)


def inputs(cyc: ArmForceCycle, cfg: Config, reject: Callable[[str], None]
           ) -> ic.ControllerInputs:
    """The joint controller's decoder on the arm's joints, one value of ``desired_force`` (the
    normal force [N]) and of ``reference_position`` (the flange's distance [m])."""
    return ic.ControllerInputs(cyc, list(cfg['joint_names']), reject, commands=1)
