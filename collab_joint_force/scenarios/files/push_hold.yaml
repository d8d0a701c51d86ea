# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: push_hold
title: 'A hand pushes 1 Nm on top of a 2.9 Nm contact (10000 N/m): hold'
section: 'issue 16: graded reactions'
duration: 3.0
desired_force: 2.9        # Nm
environment:
  stiffness: 10000.0      # N/m at the link end
# the hand: a 1 Nm step on the link at 1.5 s (the contact has settled), pushing it back from the
# surface: the measured force rises by 1 Nm on top of the tracked 2.9 Nm (F is the surface's)
disturbance: {type: steps, times: [1.5], values: [-1.0], initial: 0.0}
nodes:
  impedance_controller:
    Kv: 50000.0       # nominal stiffness wrong by x5, as in still_medium_2.9
    collision_reaction: hold
changes:   # leave the collided state: free motion from the last command, no jump
  - {time: 2.7, node: impedance_controller, call: reset}
metrics:
  collision_detect_ms: {onset: 1.5}
  false_collisions: {windows: [[0.0, 1.5]]}
  reset_step: {type: cmd_step, window: [2.6, 3.0]}
  peak_force: {window: [1.5, 2.7]}
  reaction_s: {at: 1.5}
targets:
  collision_detect_ms: {max: 30.0}
  false_collisions: {max: 0}
  reset_step: {max: 0.004}     # step_max: no command jump
  peak_force: {max: 4.2}
  reaction_s: {max: 0.05}
