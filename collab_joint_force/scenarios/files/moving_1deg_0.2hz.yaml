# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: moving_1deg_0.2hz
title: 'Surface moving 1 deg at 0.2 Hz (a hand pressing back), 2000 N/m, Fd = 2.9 Nm'
section: 'paper 5.3, Figs. 15-16, Table 2'
duration: 6.0
desired_force: 2.9
environment:
  stiffness: 2000.0
  surface_motion: {type: sine, amplitude: 0.017453, freq_hz: 0.2, start: 1.0}
nodes:
  impedance_controller:
    Kv: 10000.0
metrics:
  mean_abs_ef: {window: [1.0, 6.0]}
  contact_lost: {}
  response_s: {}
targets:
  mean_abs_ef: {max: 0.3, vs_baseline: 0.5}
claims:
  mean_abs_ef: 'average ef 0.15 Nm (Table 2)'
  response_s: 'steady state in t < 0.5 s (Table 2)'
