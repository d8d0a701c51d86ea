# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: observer_16bit
title: '16-bit link encoder (0.96 Nm torque steps): 60 s free motion at the proposed threshold'
section: 'observer issue 13 (sensor resolution)'
duration: 60.0
controller: false          # observer only: the reference goes straight to the drive
q0: 0.0
reference:                 # issue 3's free motion through the workspace
  type: sum
  terms:
    - {type: sine, amplitude: 0.3, freq_hz: 0.25, end: 60.0}
    - {type: sine, amplitude: 0.4, freq_hz: 0.05, end: 60.0}
environment:
  stiffness: 0.0           # no surface
sensor:
  link_encoder_bits: 16    # one count = 1e4 Nm/rad x 2 pi / 2^16 = 0.9587 Nm of joint torque
# The scenario hands the observer the bridge's torque_resolution (scenarios/spec.py), so the
# controller scenarios' 0.08 Nm is refused here: "collision_threshold 0.08 Nm is below 2 x the
# torque resolution 0.9587 Nm (torque_resolution): ...; use >= 1.917 Nm". Ours runs at that
# proposal; the baseline is the observer told nothing of the resolution (neither the parameter
# nor the bridge's torque_resolution topic), at 0.08 Nm.
variants:
  proposed: {observer: {collision_threshold: 1.9175}}
  unchecked: {observer: {collision_threshold: 0.08, torque_resolution: 0.0,
                         use_bridge_resolution: false}}
ours: proposed
baseline: unchecked
metrics:
  false_contacts: {}
  false_contact_s: {}
  free_residual_peak: {}
targets:
  false_contacts: {max: 0}
