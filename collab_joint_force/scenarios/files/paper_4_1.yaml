# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: paper_4_1
title: 'Disturbance of eq. 15 (3 Nm, then 5 t - 15 Nm) on a held joint, then free motion; Ka raised to 8000'
section: 'paper 4.1, Fig. 5'
duration: 9.0
controller: false          # observer only: the reference goes straight to the drive
q0: 0.0
# held at 0 until 5 s, then 0.3 (1 - cos(pi (t - 5))) rad of smooth free motion
reference:
  type: sum
  terms:
    - {type: steps, times: [5.0], values: [0.3], initial: 0.0}
    - {type: sine, amplitude: 0.3, freq_hz: 0.5, phase: -1.5707963267948966, start: 5.0}
disturbance: {type: paper_eq15}
environment:
  stiffness: 0.0           # no surface
# The paper's Ka = 2000 (wn = 44.7 rad/s) flags the step after 16 ms and the ramp after 48 ms,
# beyond the observer issue's 15 / 30 ms: Ka is raised to 8000 (wn = 89.4 rad/s, Kb for
# critical damping zeta = Kb sqrt(Ka) / 2 = 1), as that issue allows. The first-order observer
# gets the same bandwidth, K1 = wn, so the two differ only in their order.
nodes:
  observer:
    collision_threshold: 0.3   # Nm, the paper's
    Ka: 8000.0
    Kb: 0.022360679774997897
    K1: 89.44271909999159
variants:
  somo: {observer: {order: 2}}     # the paper's second-order observer
  fomo: {observer: {order: 1}}     # De Luca's first-order observer
ours: somo
baseline: fomo
metrics:
  overshoot_ratio: {window: [1.0, 2.0], y0: 0.0, y1: 3.0}
  plateau_abs_err: {window: [1.5, 2.0]}
  detect_step_ms: {type: detect_ms, window: [0.5, 2.5]}
  detect_ramp_ms: {type: detect_ms, window: [2.5, 4.5]}
  false_contacts: {}
  false_contact_s: {}
  free_residual_peak: {windows: [[0.2, 0.99], [5.0, 9.0]]}
  free_noise_std: {type: noise_std, windows: [[0.2, 0.99], [5.0, 9.0]]}
targets:
  overshoot_ratio: {max: 0.02}
  plateau_abs_err: {max: 0.05}
  detect_step_ms: {max: 15.0}
  detect_ramp_ms: {max: 30.0}
  false_contacts: {max: 0}
claims:
  overshoot_ratio: 'no overshoot or oscillation (Fig. 5)'
  detect_step_ms: 'detected with a 0.3 Nm threshold (Fig. 5)'
