# Defaults of the sim_bridge node (generated from its schema by
# tools/gen_config.py; test/test_config.py checks the two agree).
sim_bridge:
  ros__parameters:
    # name of the simulated joint (robot panda: its joints from the URDF, this left at ['joint1'] or equal to them), read-only at run time
    joint_names: ["joint1"]
    # what is simulated: the paper's joint, or the Panda, 7 joints from its URDF, each the flexible joint, a contact plane under the flange (one of: single_joint, panda), read-only at run time
    robot: 'single_joint'
    # the joints position_command carries, in its order (['']: every joint the bridge publishes); the others keep their command, the initial posture (as ros2_control's forward_position_controller commands its joints only): robot panda with a single-joint impedance_controller on one of its joints, read-only at run time
    command_joints: [""]
    # robot panda: initial joint angles (the ready posture) [rad] [-3.14159, 3.14159], read-only at run time
    arm_q0: [0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]
    # robot panda: a point mass 5 cm beyond the flange that the observer is not told about [kg] [0, 20], read-only at run time
    arm_payload: 0.0
    # robot panda: the simulated links' masses and inertias are the URDF's times 1 + this (the model error of a real arm) [-0.5, 0.5], read-only at run time
    arm_mass_error: 0.0
    # robot panda: the horizontal contact plane lies this far below the flange at arm_q0 (surface_stiffness, _damping apply; surface_motion is in m along its upward normal) [m] [-1, 1]
    ee_surface_offset: 0.002
    # clock: wall = real time at rate; lockstep = simulated time, publishes /clock, steps when the command arrives (one of: wall, lockstep), read-only at run time
    mode: 'wall'
    # joint_states rate (the paper: T = 2 ms) [Hz] [10, 5000], read-only at run time
    rate: 500.0
    # lockstep: wall time to wait for a command before stepping anyway [s] [0.0001, 10]
    lockstep_timeout: 0.05
    # the plant does not advance: lockstep publishes nothing (start paused, unpause once every listener is connected); wall keeps publishing the frozen state
    paused: false
    # initial link angle (0 = horizontal) [rad] [-3.14159, 3.14159], read-only at run time
    q0: 0.0
    # seed of the sensor noise [0, 2.14748e+09], read-only at run time
    seed: 0
    # lowest accepted position command (clamped) [rad] [-6.28319, 6.28319], read-only at run time
    q_min: -3.141592653589793
    # highest accepted position command (clamped) [rad] [-6.28319, 6.28319], read-only at run time
    q_max: 3.141592653589793
    # a command older than this is reported stale (the servo keeps holding it) [s] [0.001, 60], read-only at run time
    command_timeout: 0.1
    # contact surface position qe [rad] [-3.14159, 3.14159]
    surface_position: 0.2
    # profile added to surface_position, YAML flow, e.g. {type: sine, amplitude: 0.0087, freq_hz: 0.2} (empty = still)
    surface_motion: ''
    # surface stiffness at the link end (0 = no surface) [N/m] [0, 1e+08]
    surface_stiffness: 10000.0
    # profile of the stiffness overriding surface_stiffness, YAML flow, e.g. {type: paper_eq16} (empty = constant)
    stiffness_schedule: ''
    # surface damping at the link end [N s/m] [0, 10000]
    surface_damping: 0.0
    # +1: the surface lies toward +q, -1: toward -q [-1, 1]
    surface_side: 1
    # external torque profile on the link, YAML flow, e.g. {type: paper_eq15} (empty = none)
    disturbance: ''
    # load at the link end (paper Table 1) [kg] [0, 50], read-only at run time
    link_mass: 1.5
    # link length (paper Table 1) [m] [0.01, 2], read-only at run time
    link_length: 0.25
    # reported effort: joint_torque = K_t (theta - q) from the two encoders; motor_current = the motor torque (sensorless) (one of: joint_torque, motor_current)
    effort_source: 'joint_torque'
    # torque measurement noise [Nm] [0, 10]
    effort_noise_std: 0.01
    # torque measurement bias [Nm] [-10, 10]
    effort_bias: 0.0
    # motor encoder resolution (0 = exact) [bit] [0, 32]
    motor_encoder_bits: 17
    # link encoder resolution (0 = exact); with K_t = 1e4 Nm/rad 19 bits resolve only 0.12 Nm of joint torque, 21 bits 0.03 Nm [bit] [0, 32]
    link_encoder_bits: 21
    # drive position servo bandwidth [Hz] [0.5, 70]
    servo_bandwidth_hz: 20.0
    # motor-side Coulomb friction (link side) [Nm] [0, 20]
    motor_coulomb: 0.5
    # motor-side viscous friction (link side) [Nm s/rad] [0, 20]
    motor_viscous: 0.3
    # link-side Coulomb friction [Nm] [0, 20]
    link_coulomb: 0.05
    # link-side viscous friction [Nm s/rad] [0, 20]
    link_viscous: 0.02
