"""Any serial arm from its URDF: M(q), C(q, q') and G(q) from pinocchio (issue 26).

:class:`UrdfModel` is a :class:`~collab_joint_force.core.dynamics.RigidBodyModel`, so the
momentum observers of ``core/observer`` (written for ``n`` joints: paper eqs. 1-8) run on it
unchanged. It evaluates, with pinocchio's recursive algorithms on the parsed model:

* ``M(q)``: the composite rigid-body algorithm (``crba``; pinocchio fills the upper triangle,
  mirrored here);
* ``C(q, q')``: ``computeCoriolisMatrix``, which is the factorization with ``M' = C + C^T``
  (paper eq. 4) the observers need, as ``core/dynamics.py`` requires of every model;
* ``G(q)``: ``computeGeneralizedGravity``, gravity ``-9.81 m/s^2`` along the base's z axis;

and, for the end effector, the frame's placement and its Jacobian in the base-aligned frame at
the frame's origin (``LOCAL_WORLD_ALIGNED``: the wrench a joint torque estimate maps to through
``J^T`` is expressed in the base's axes).

The joints are the model's 1-dof joints (revolute, continuous, prismatic) in the order
``joint_names`` gives (the observer's parameter; the others are locked at zero, a reduced
model); a continuous joint's angle goes to pinocchio as (cos q, sin q). A URDF with planar or
floating joints, or without a named joint, is refused with the reason. ``robot_description``
is the URDF text, the string robot_state_publisher takes. Pinocchio is imported here only,
so the core stays numpy.
"""

from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from collab_joint_force.core.dynamics import GRAVITY, RigidBodyModel
from .errors import UrdfError

__all__ = ['UrdfError', 'UrdfModel']


def _pinocchio():
    try:
        import pinocchio
    except ImportError as exc:   # pragma: no cover - the package depends on it
        raise UrdfError(f'model urdf needs pinocchio (pip install pin): {exc}') from None
    return pinocchio


class UrdfModel(RigidBodyModel):
    """Rigid-body dynamics of the arm in ``robot_description`` (module docstring).

    ``joint_names``: the joints observed, in order (all of the model's joints by default, in
    the model's order); ``ee_frame``: the end-effector frame (the URDF's last link by default).
    """

    def __init__(self, robot_description: str,
                 joint_names: Optional[Sequence[str]] = None,
                 ee_frame: Optional[str] = None) -> None:
        pin = _pinocchio()
        self._pin = pin
        self.urdf = robot_description
        try:
            model = pin.buildModelFromXML(robot_description)
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f'robot_description is not a usable URDF: {exc}') from None
        multi = [model.names[i] for i in range(1, model.njoints) if model.joints[i].nv != 1]
        if multi:
            raise UrdfError(f'the URDF has joints of more than one degree of freedom {multi} '
                            f'(planar or floating); only revolute, continuous and prismatic '
                            f'joints are supported')
        names = [model.names[i] for i in range(1, model.njoints)]
        if joint_names is None:
            joint_names = names
        missing = [j for j in joint_names if j not in names]
        if missing:
            raise UrdfError(f'joint(s) {missing} not in the URDF (it has {names})')
        if len(joint_names) != model.nv:
            locked = [j for j in names if j not in joint_names]
            q_ref = pin.neutral(model)
            ids = [model.getJointId(j) for j in locked]
            model = pin.buildReducedModel(model, ids, q_ref)
        self.model = model
        self.data = model.createData()
        self.model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
        self.joint_names: Tuple[str, ...] = tuple(joint_names)
        order = [model.getJointId(j) for j in joint_names]
        self._idx = np.array([model.joints[i].idx_v for i in order], dtype=int)
        # a continuous joint is (cos q, sin q) in pinocchio's configuration (nq 2, nv 1)
        self._iq = np.array([model.joints[i].idx_q for i in order], dtype=int)
        self._circle = np.array([model.joints[i].nq == 2 for i in order], dtype=bool)
        self.n = len(joint_names)
        frame = ee_frame if ee_frame is not None else model.frames[model.nframes - 1].name
        if not model.existFrame(frame):
            raise UrdfError(f'ee_frame {frame!r} is not a frame of the URDF')
        self.ee_frame = frame
        self._ee = model.getFrameId(frame)
        # our joints are the model's, in its order, all 1-dof in q: no index mapping needed
        self._same = bool(self.n == model.nv and np.array_equal(self._idx, np.arange(model.nv)))
        self._any_circle = bool(self._circle.any())
        self._neutral = np.array(pin.neutral(model))
        lo = model.lowerPositionLimit[self._iq].copy()
        hi = model.upperPositionLimit[self._iq].copy()
        self.q_lower = np.where(self._circle, -np.inf, lo)
        self.q_upper = np.where(self._circle, np.inf, hi)

    @property
    def root_frame(self) -> str:
        """The URDF's root link (the base frame every pose and Jacobian here is given in)."""
        pin = self._pin
        for f in self.model.frames:
            if f.type == pin.FrameType.BODY and f.parentJoint == 0:
                return str(f.name)
        return 'world'

    def _full(self, x: np.ndarray) -> np.ndarray:
        """A velocity, acceleration or torque of our joints as the model's (nv,)."""
        if self._same:
            return np.asarray(x, dtype=float)
        v = np.zeros(self.model.nv)
        v[self._idx] = np.asarray(x, dtype=float)
        return v

    def _config(self, q: np.ndarray) -> np.ndarray:
        """Joint angles as the model's configuration (nq,): a continuous joint's as
        (cos q, sin q)."""
        q = np.asarray(q, dtype=float)
        if self._same and not self._any_circle:
            return q
        c = self._neutral.copy()
        c[self._iq] = np.where(self._circle, np.cos(q), q)
        c[self._iq[self._circle] + 1] = np.sin(q[self._circle])
        return c

    def _ours(self, m: np.ndarray) -> np.ndarray:
        if self._same:
            return m
        return m[np.ix_(self._idx, self._idx)] if m.ndim == 2 else m[self._idx]

    def inertia(self, q: np.ndarray) -> np.ndarray:
        m = self._pin.crba(self.model, self.data, self._config(q))
        m = np.triu(m) + np.triu(m, 1).T
        return self._ours(m)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        c = self._pin.computeCoriolisMatrix(self.model, self.data, self._config(q),
                                            self._full(qd))
        return self._ours(np.array(c))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self._ours(np.array(
            self._pin.computeGeneralizedGravity(self.model, self.data, self._config(q))))

    def with_payload(self, mass: float, com: Sequence[float]) -> 'UrdfModel':
        """This arm with a point mass ``mass`` [kg] at ``com`` [m] (the last joint's frame) added
        to its last body (an identified payload: :mod:`.payload`)."""
        new = UrdfModel(self.urdf, self.joint_names, self.ee_frame)
        last = new.model.njoints - 1
        new.model.inertias[last] = new.model.inertias[last] + self._pin.Inertia(
            float(mass), np.asarray(com, dtype=float), np.zeros((3, 3)))
        new.data = new.model.createData()
        return new

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``M q'' + C q' + G`` by the recursive Newton-Euler algorithm (``rnea``) [Nm]."""
        return self._ours(np.array(self._pin.rnea(self.model, self.data, self._config(q),
                                                  self._full(qd), self._full(qdd))))

    def ee_pose(self, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """The end-effector frame's position [m] and rotation matrix in the base frame."""
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self._config(q))
        pose = self.data.oMf[self._ee]
        return np.array(pose.translation), np.array(pose.rotation)

    def point_jacobian(self, q: np.ndarray, frame: str, point: np.ndarray) -> tuple:
        """The world position [m] of ``point`` (in ``frame``'s own axes, from its origin) and
        its 3 x n translational Jacobian: ``J_p = J_v - [r]_x J_w`` with ``r`` the point's
        offset in base-aligned axes (a force ``f`` there acts on the joints as ``J_p^T f``)."""
        pin = self._pin
        fid = self.model.getFrameId(frame)
        pin.framesForwardKinematics(self.model, self.data, self._config(q))
        pose = self.data.oMf[fid]
        r = np.array(pose.rotation) @ np.asarray(point, dtype=float)
        j = np.array(pin.computeFrameJacobian(self.model, self.data, self._config(q), fid,
                                              pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
        rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        return np.array(pose.translation) + r, (j[:3] - rx @ j[3:])[:, self._idx]

    def ee_jacobian(self, q: np.ndarray) -> np.ndarray:
        """The end effector's 6 x n Jacobian (linear rows first) in base-aligned axes at the
        frame's origin: ``[v; w] = J q'``."""
        pin = self._pin
        j = pin.computeFrameJacobian(self.model, self.data, self._config(q), self._ee,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(j)[:, self._idx]
