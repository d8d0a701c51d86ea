# Scenario of the demo (python -m collab_joint_force.demo); format: scenarios/spec.py.
name: sensorless_medium_0.8
title: 'Still 10000 N/m surface, Fd = 0.8 Nm, torque from the motor current (no joint sensor)'
section: 'not in the paper: the sensorless torque source of the controller issue'
duration: 3.0
desired_force: 0.8
environment:
  stiffness: 10000.0
sensor:
  effort_source: motor_current    # the drive's motor torque: motor friction and inertia show
nodes:
  observer:
    # what the observer must model now: the reflected rotor inertia J N^2 = 2e-5 * 100^2 and
    # the motor-side friction too (the simulated 0.5 + 0.05 Nm, 0.3 + 0.02 Nm s/rad, + 10 %)
    inertia_extra: 0.2
    friction_coulomb: 0.605
    friction_viscous: 0.352
  impedance_controller:
    Kv: 50000.0
metrics:
  ss_mean_abs_ef: {window: [2.0, 3.0]}
  settle_s: {}
  overshoot: {}
  contact_lost: {}
# no targets: the issue asks only that it completes safely and that the error is reported
# (static friction bounds it)
claims:
  ss_mean_abs_ef: 'not in the paper (it uses the joint torque sensor)'
