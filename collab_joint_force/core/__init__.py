"""The algorithms, pure numpy: no rclpy, no clock (``dt`` and state explicit).

Owns the estimation, the control law and the simulation; imports only ``core/``, numpy and the
standard library. Within it: ``observer`` and ``sim`` use ``dynamics``; ``law`` uses neither
the observer nor the simulation (it gets their outputs as arrays); ``closed_loop`` alone uses
all three.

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
