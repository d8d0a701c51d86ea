# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: collision_push_detect
title: 'A 1 Nm push on top of 2.9 Nm tracking on 10000 N/m: detected as a collision'
section: 'issue 16 (collision as a surprise, not as contact)'
duration: 3.0
desired_force: 2.9        # Nm
environment:
  stiffness: 10000.0
# the hand: a 1 Nm step on the link at t = 2 s, in the sense of the surface's reaction (the
# surface lies toward +q and pushes in -q): on top of the tracked force, the estimate grows
# from -2.9 to -3.9 Nm. Reaction left at the controller's default.
disturbance: {type: steps, times: [2.0], values: [-1.0], initial: 0.0}
nodes:
  impedance_controller:
    Kv: 50000.0
metrics:
  collision_detect_ms: {onset: 2.0}
  false_collisions: {windows: [[0.0, 2.0]]}
  collision_residual_peak: {windows: [[0.0, 2.0]]}
targets:
  collision_detect_ms: {max: 30.0}
  false_collisions: {max: 0}
