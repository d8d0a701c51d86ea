"""The algorithms, pure numpy: no rclpy, no clock (``dt`` and state explicit).

Owns the estimation, the control law, the simulation and their scores.

May import: ``core/``, numpy and the standard library. Within it, lowest first: ``dynamics``
and ``metrics`` (the shared ground); ``observer``, ``sim`` and ``law`` over the ground, none
importing another (the law gets the observer's and the plant's outputs as arrays); the
closed-loop stepper over those three.

* :mod:`.dynamics`: rigid-body link models M(q), C(q, q'), G(q)
* :mod:`.metrics`: scores of force-tracking and observer runs
* :mod:`.arrays`: the array-like type of the core's signatures
* :mod:`.observer`: the momentum observer and what runs beside it (contact, collision,
  identification), one per-sample cycle
* :mod:`.law`: the variable impedance force law and the controller's per-cycle rules
* :mod:`.sim`: the simulated flexible joint, its environment and time profiles
* :mod:`.closed_loop`: the one closed-loop stepper: plant, observer cycle and controller cycle
  in lockstep (the sweep's loop)
"""
