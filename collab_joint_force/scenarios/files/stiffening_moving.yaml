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
  # (above_force_max_s and held_above_max_s: implicit, target 0.) Two collisions happen here
  # and are flagged, both true (docs/safety.md, "Collisions"): at 1.2 s the x25 step, a force
  # step 0.8 -> 19.7 Nm in one period (residual -10 Nm, 130x the threshold) that throws the
  # link off at more than contact_speed_max: a speed stop, holding; at about 2.1 s the surface,
  # moving back, presses the held link with 3.1 Nm (residual -1.05 Nm, Fd = 1 Nm).
  # None before the step (target 0), and the step is detected as the push is (30 ms)
  false_collisions: {windows: [[0.0, 1.2]]}
  impacts: {type: false_collisions, windows: [[1.2, 6.0]]}
  collision_detect_ms: {onset: 1.2}
targets:
  peak_force: {max: 25.0}      # force_max: the step itself stays below it, the hold must too
  false_collisions: {max: 0.0}
  collision_detect_ms: {max: 30.0}
