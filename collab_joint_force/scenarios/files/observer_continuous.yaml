# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: observer_continuous
title: 'Observer load +20 %, friction +30 %, identify_continuous: 60 s free motion, then a still 10000 N/m surface'
section: 'observer issue 13 (continuous identification, no blinding)'
duration: 65.0
controller: false          # observer only: the reference goes straight to the drive
q0: 0.0
# issue 3's free motion for 60 s (it never reaches the surface at 0.8 rad: at most 0.7), then
# to 4 mrad before the surface and into it at 0.01 rad/s, as the controller scenarios approach
reference:
  type: sum
  terms:
    - {type: sine, amplitude: 0.3, freq_hz: 0.25, end: 60.0}
    - {type: sine, amplitude: 0.4, freq_hz: 0.05, end: 60.0}
    - {type: piecewise_linear, times: [60.0, 62.0, 65.0], values: [0.0, 0.796, 0.826]}
environment:
  surface_position: 0.8
  stiffness: 10000.0       # still_medium's surface
# the issue's wrong model; Ka 8000 as in paper_4_1 (with Ka 2000 the observer's own ramp lag
# alone is ~37 ms at this rate, beyond the 30 ms target)
nodes:
  observer:
    collision_threshold: 0.3
    Ka: 8000.0
    Kb: 0.022360679774997897
    load_mass: 1.8
    friction_coulomb: 0.065
    friction_viscous: 0.026
variants:
  continuous: {observer: {identify_continuous: true}}
  fixed: {observer: {identify_continuous: false}}    # main's observer: the flag stays on
ours: continuous
baseline: fixed
metrics:
  false_contacts: {windows: [[0.0, 60.0]]}
  false_contact_s: {windows: [[0.0, 60.0]]}
  free_residual_peak: {windows: [[10.0, 60.0]]}
  detect_contact_ms: {type: detect_ms, window: [61.0, 65.0]}
targets:
  false_contact_s: {max: 2.0}
  detect_contact_ms: {max: 30.0}
