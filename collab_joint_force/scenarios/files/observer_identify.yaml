# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: observer_identify
title: 'Observer load +20 %, friction +30 %: one ~/identify after 5 s of free motion, 63 s free, then the 4.1 step'
section: 'observer issue 13 (payload identification); step of paper 4.1'
duration: 70.5
controller: false          # observer only: the reference goes straight to the drive
q0: 0.0
# issue 3's free motion through the workspace (0.6 rad at 0.25 Hz plus 0.8 rad at 0.05 Hz),
# each sine ending where it is zero, so the link is held at 0 from 68 s
reference:
  type: sum
  terms:
    - {type: sine, amplitude: 0.3, freq_hz: 0.25, end: 68.0}
    - {type: sine, amplitude: 0.4, freq_hz: 0.05, end: 60.0}
disturbance: {type: steps, times: [69.5], values: [3.0], initial: 0.0}   # the 4.1 step
environment:
  stiffness: 0.0           # no surface
# The observer's model is wrong as in the issue: load 1.8 kg for the plant's 1.5, friction
# 0.065 Nm / 0.026 Nm s/rad for 0.05 / 0.02: a 0.74 Nm gravity error, a false contact held
# from the start. At 5 s the scenario calls /observer/identify (as `ros2 service call`); the
# result goes through the parameters (recorded in the bag's /parameter_events). Ka 8000 as in
# paper_4_1 (the 15 ms step target).
nodes:
  observer:
    collision_threshold: 0.3
    Ka: 8000.0
    Kb: 0.022360679774997897
    load_mass: 1.8
    friction_coulomb: 0.065
    friction_viscous: 0.026
changes:
  - {time: 5.0, node: observer, call: identify}
# the baseline is an oracle: the observer given the plant's true values (identify is called
# on it too, and has next to nothing to correct)
variants:
  identified: {observer: {}}
  true_model: {observer: {load_mass: 1.5, friction_coulomb: 0.05, friction_viscous: 0.02}}
ours: identified
baseline: true_model
metrics:
  false_contact_s_before: {type: false_contact_s, windows: [[0.0, 5.0]]}
  false_contacts: {windows: [[5.5, 68.0]]}
  false_contact_s: {windows: [[5.5, 68.0]]}
  free_residual_peak: {windows: [[5.5, 68.0]]}
  detect_step_ms: {type: detect_ms, window: [69.0, 70.5]}
targets:
  false_contacts: {max: 0}
  false_contact_s: {max: 0}
  free_residual_peak: {max: 0.1}
  detect_step_ms: {max: 15.0}
