# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: paper_4_3
title: 'Stiffness 10000 -> 8000 -> 2000 N/m at t = 2, 3 s (eq. 16), Fd = 3 Nm'
section: 'paper 4.3, Fig. 7'
duration: 4.5
desired_force: 3.0
environment:
  stiffness: {type: paper_eq16}
nodes:
  impedance_controller:
    Kv: 50000.0
metrics:
  overshoot: {window: [2.0, 4.5]}
  recovery_s: {changes: [2.0, 3.0]}
  ss_mean_abs_ef: {window: [3.5, 4.5]}
targets:
  overshoot: {max: 0.05}
  recovery_s: {max: 0.4, vs_baseline: 0.5}
claims:
  overshoot: 'the baseline overshoot reaches Fe = -0.7 Nm (Fig. 7)'
  recovery_s: 'more stable than the baseline at each change (Fig. 7)'
