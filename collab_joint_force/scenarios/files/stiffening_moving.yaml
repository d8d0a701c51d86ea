# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: stiffening_moving
title: 'A moving surface stiffens x25 under the link (2000 -> 50000 N/m, 0.3 deg at 0.5 Hz), Fd = 1 Nm'
section: 'issue 24: the force limit holds in every state'
duration: 6.0
desired_force: 1.0
environment:
  stiffness: {type: steps, times: [1.2], values: [50000.0], initial: 2000.0}
  surface_motion: {type: sine, amplitude: 0.005236, freq_hz: 0.5, start: 1.0}
nodes:
  impedance_controller:
    Kv: 10000.0
metrics:
  peak_force: {window: [1.2, 6.0]}
  # (above_force_max_s and held_above_max_s: implicit, target 0.) The x25 step is no
  # collision but the detector flags it: declared without a target here, that is issue 24's
  # item 3 (the expectation's own uncertainty), not this scenario's point
  false_collisions: {windows: [[0.0, 6.0]]}
targets:
  peak_force: {max: 25.0}      # force_max: the step itself stays below it, the hold must too
