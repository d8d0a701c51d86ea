"""The force law: the variable impedance controller (paper eqs. 8-14) and the controller's
per-cycle rules. Imports only ``core/law``, numpy and the standard library.

* :mod:`.controller`: the force law, ``ImpedanceController``
* :mod:`.base`: its construction, configuration, reset and hold
* :mod:`.config`: its parameters (``ImpedanceConfig``) and their checks
* :mod:`.status`: its status record, phases and clamp flags
* :mod:`.state`: its state, constants and per-cycle record
* :mod:`.stages`: its cycle, first half (inputs to force errors)
* :mod:`.integration`: its cycle, second half (gains to the clamped command)
* :mod:`.estimator`: the lag model and the stiffness estimator
* :mod:`.expect`: the law's expectation of the observer's estimate
* :mod:`.reactions`: graded reactions to a collision and the hard limits
* :mod:`.cycle`: the controller's input rules (shared by node, replay and sweep)
* :mod:`.safety`: the final safety stage every command passes (issue 24, ``docs/safety.md``)
"""
