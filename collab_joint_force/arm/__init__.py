"""The n-joint arm (issue 26): the rigid-body terms of any serial arm, and the simulated arm.

Owns the URDF-backed model, the description of the arm the package simulates and its
simulation.

* :mod:`.urdf`: ``UrdfModel``, M, C, G, the end effector's pose and Jacobian by pinocchio
* :mod:`.errors`: ``UrdfError``, a robot description that cannot be used
* :mod:`.panda`: the Panda's URDF written from its kinematic and inertial tables
* :mod:`.plant`: the simulated arm, each joint the flexible joint, a plane at the flange
* :mod:`.payload`: an end-effector payload fitted to the observer's residual in free motion
* :mod:`.cartesian`: the flange's virtual joint the force law runs on, the wrench estimate, the
  differential inverse kinematics
* :mod:`.force_cycle`: ``ArmForceCycle``, the law's input rules and cycle on the virtual joint
  behind the arm's joint-space inputs (the end-effector controller node's and the offline
  loop's)

May import: ``core/``, numpy, the standard library and pinocchio (``urdf.py`` only).
"""
