# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: still_stiff_0.2
title: 'Still metal-like surface, 100000 N/m, Fd = 0.2 Nm'
section: 'paper 5.2, Figs. 11, 13, 14'
duration: 3.0
desired_force: 0.2        # Nm
environment:
  stiffness: 100000.0      # N/m at the link end
nodes:
  impedance_controller:
    Kv: 500000.0       # nominal stiffness wrong by x5 (the environment is unknown)
metrics:
  ss_mean_abs_ef: {window: [2.0, 3.0]}
  settle_s: {}
  overshoot: {}
targets:
  ss_mean_abs_ef: {max: 0.03}
  settle_s: {max: 0.5}
  overshoot: {max: 0.25}
claims:
  ss_mean_abs_ef: 'ef < 0.04 Nm (5.2, Fig. 14)'
