"""The algorithms, pure numpy: no rclpy, no clock (``dt`` and state explicit).

* :mod:`.dynamics`: rigid-body link models M(q), C(q, q'), G(q)
* :mod:`.plant`: the flexible joint with its drive servo and sensors
* :mod:`.plant_config`: the plant's parameters, checks and readings
* :mod:`.environment`: the contact surface and the disturbance torque
* :mod:`.profiles`: declarative time profiles f(t)
* :mod:`.observer`: the momentum observers (first and second order)
* :mod:`.observer_discrete`: their exact discretization and the gain region
* :mod:`.observer_state`: the observers' state and result records (their state interface)
* :mod:`.observer_batch`: batch stepping over a whole recording
* :mod:`.observer_limits`: the bias re-zero's and the sensor resolution's limits
* :mod:`.contact`: contact detection on the estimate
* :mod:`.collision`: collision detection: the estimate against what the controller expects
* :mod:`.identification`: payload and friction identification (RLS)
* :mod:`.payload`: the identification online beside the observer, the model-error check
* :mod:`.impedance`: the force law, ``ImpedanceController``
* :mod:`.impedance_config`: its parameters (``ImpedanceConfig``) and their checks
* :mod:`.impedance_status`: its status record, phases and clamp flags
* :mod:`.impedance_base`: its construction, configuration, reset and hold
* :mod:`.impedance_state`: its state, constants and per-cycle record
* :mod:`.impedance_stages`: its cycle, first half (inputs to force errors)
* :mod:`.impedance_output`: its cycle, second half (gains to the clamped command)
* :mod:`.impedance_estimator`: the lag model and the stiffness estimator
* :mod:`.impedance_expect`: the law's expectation of the observer's estimate
* :mod:`.reactions`: graded reactions to a collision and the hard limits
* :mod:`.cia402`: the CiA 402 drive logic, transport-free
* :mod:`.metrics`: scores of force-tracking and observer runs
"""
