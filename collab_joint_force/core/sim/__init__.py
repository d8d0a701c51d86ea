"""The simulated joint: the flexible joint with its drive servo and sensors, the contact surface
and disturbances, time profiles.

May import: ``core.dynamics`` (the core's shared ground), numpy and the standard library; not
the observer or the law.

* :mod:`.plant`: the flexible joint with its drive servo and sensors
* :mod:`.plant_config`: the plant's parameters, checks and readings
* :mod:`.environment`: the contact surface and the disturbance torque
* :mod:`.profiles`: declarative time profiles f(t)
"""
