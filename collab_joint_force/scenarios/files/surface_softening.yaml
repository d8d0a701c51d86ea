# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: surface_softening
title: 'Surface softening 10000 -> 2000 N/m at 1.5 s while pressing 2.9 Nm: no collision'
section: 'issue 16: an intended contact changing is no collision'
duration: 3.0
desired_force: 2.9
environment:
  stiffness: {type: steps, times: [1.5], values: [2000.0], initial: 10000.0}
nodes:
  impedance_controller:
    Kv: 50000.0
metrics:
  reactions: {}
  recovery_s: {changes: [1.5]}
  peak_force: {window: [1.5, 3.0]}
targets:
  reactions: {max: 0}
  recovery_s: {max: 0.5}
