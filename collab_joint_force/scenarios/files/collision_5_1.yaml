# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: collision_5_1
title: 'Free motion into a hand (2000 N/m): stop with a small force, resume when it leaves'
section: 'paper 5.1, Fig. 9'
duration: 6.0
q0: 0.0
# free motion at 0.1 rad/s (25 mm/s at the link end) toward 0.5 rad, through the hand at 0.3
reference: {type: ramp, start: 0.0, initial: 0.0, slope: 0.1, end: 5.0}
desired_force: 0.3         # Nm: hold the hand with a small force once it is felt
environment:
  surface_position: 0.3
  stiffness: 2000.0
changes:
  - {time: 4.0, node: sim_bridge, set: {surface_stiffness: 0.0}}   # the hand leaves
nodes:
  observer:
    collision_threshold: 0.2   # Nm, the paper's value for the hand (5.1)
  impedance_controller:
    Kv: 10000.0
    # the paper's free motion at 0.1 rad/s with a desired force set: above the guarded
    # approach's 0.01 rad/s default, which would crawl toward the hand (the experiment is the
    # collision at speed, not a gentle approach)
    approach_speed: 0.12
    # the paper's reaction to the hand (5.1): stop with a small force, resume when it leaves
    # through the reaction machinery (a latching reaction would hold until ~/reset)
    collision_reaction: stop_and_resume
metrics:
  peak_force: {}
  detect_ms: {window: [0.0, 4.0]}
  resume_s: {}
# the paper gives no figure here: these targets are the demo's own ("a small contact force",
# "resumes immediately"); detect_ms is reported only (Ka = 2000 as in the paper's 5.1)
targets:
  peak_force: {max: 1.0}
  resume_s: {max: 1.0}
claims:
  peak_force: 'stops with only a small contact force (5.1)'
  resume_s: 'resumes free motion immediately (5.1)'
