# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: paper_4_2_2000
title: 'Sinusoidal desired force 2.9 + sin(pi (t - 1)) Nm, constant 2000 N/m'
section: 'paper 4.2, Fig. 6'
duration: 5.0
desired_force: {type: sine, offset: 2.9, amplitude: 1.0, freq_hz: 0.5, start: 1.0}
environment:
  stiffness: 2000.0
nodes:
  impedance_controller:
    Kv: 10000.0
metrics:
  rms_ef: {window: [1.0, 5.0]}
  max_abs_ef: {window: [1.0, 5.0]}
  overshoot: {}
targets:
  rms_ef: {max: 0.3, vs_baseline: 0.5}
claims:
  max_abs_ef: 'the baseline error reaches -2 Nm (Fig. 6)'
  overshoot: 'initial overshoot much smaller than the baseline (Fig. 6)'
