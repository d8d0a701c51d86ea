# Defaults of the impedance_controller node (generated from its schema by
# tools/gen_config.py; test/test_config.py checks the two agree).
impedance_controller:
  ros__parameters:
    # joints to control, matched by name, read-only at run time
    joint_names: ["joint1"]
    # link length, converts N/m at the link end to Nm/rad [m] [0.01, 5], read-only at run time
    link_length: 0.25
    # +1: the environment lies toward +q, -1: toward -q [-1, 1], read-only at run time
    surface_side: 1
    # force law: adaptive = variable impedance (ours), constant = the constant-impedance baseline (one of: adaptive, constant)
    law: 'adaptive'
    # admittance inertia (paper Table 1) [Nm s^2/rad] [0.001, 1000]
    M: 1.2
    # admittance damping (paper Table 1) [Nm s/rad] [0.01, 10000]
    B: 45.0
    # nominal environment stiffness at the link end (need not be right) [N/m] [10, 1e+07]
    Kv: 10000.0
    # adaptive damping update rate [1/sample] [0, 10]
    sigma: 0.01
    # stiffness at which M and B apply unscaled [N/m] [10, 1e+07]
    k_design: 10000.0
    # free-motion stiffness toward the reference [Nm/rad] [0, 100000]
    K_free: 300.0
    # surface velocity feedforward: the surface's own motion, estimated from the link and force rates, fed forward and predicted (0 = off, the law as before it) [0, 1]
    ve_ff: 1.0
    # command from the predicted surface: follow the surface estimate's position predicted over the loop's delay plus Fd / k_hat, and re-contact at its pace (false: the admittance alone, the law before issue 23)
    env_command: false
    # surface estimate: spectral density of the surface's jerk (how fast it may change its motion) [(rad/s^3)^2 s] [0, 1e+08]
    env_q_jerk: 0.01
    # surface estimate: random walk of ln k (how fast the stiffness may change) [1/s] [0, 1000]
    env_q_logk: 0.02
    # surface estimate: noise std of its force measurement (the joint torque and the observer combined) [Nm] [0.0001, 10]
    env_r: 0.1
    # surface estimate: prior std of the surface's velocity at a first contact (small: a still surface is the likelier, the joint approaching a receding one the rarer) [rad/s] [1e-05, 10]
    env_std_v: 0.003
    # the command uses the surface estimate once the std of its ln k is below this [0.001, 10]
    env_k_gate: 0.5
    # after a contact loss the command follows the estimated surface this long [s] [0, 10]
    env_memory: 0.5
    # the command from the predicted surface moves at most this fast relative to it (the joint torque carries the link inertia: a jerk of the command feeds back through the estimate) [rad/s] [0.0001, 100]
    env_slew: 0.02
    # integral gain on the force error remaining with the command from the predicted surface [1/s] [0, 100]
    env_ki: 0.0
    # guarded approach: with a desired force set and no contact flagged, the command moves toward the surface at most this fast (0.01 rad/s = 2.5 mm/s at 0.25 m) [rad/s] [0.0001, 1]
    approach_speed: 0.01
    # time constant of the desired-force ramp at onset and on steps [s] [0.001, 10]
    ramp_tau: 0.05
    # observer bandwidth sqrt(Ka) the law compensates [rad/s] [0, 10000]
    obs_wn: 44.7
    # observer and servo lag compensation of the adaptive law (none = the paper read literally) (one of: predict, none)
    lag_comp: 'predict'
    # stiffest surface this configuration is meant for: fixed-gain laws (constant) are only stable below about 1.1e4 N/m with B = 45 [N/m] [10, 1e+07]
    k_env_max: 100000.0
    # what an unexpected collision does: ignore (log only), hold (freeze the command), soften (ramp the tracked force to zero over soften_time, keeping contact), retract (back away from the surface by retract_distance), stop_and_resume (paper 5.1: hold with stop_force, resume when the obstacle leaves); all but ignore and stop_and_resume stay collided until ~/reset (one of: ignore, hold, soften, retract, stop_and_resume)
    collision_reaction: 'soften'
    # soften: the tracked force ramps to zero over this [s] [0.01, 10]
    soften_time: 0.5
    # retract: back away from the surface this far from the command at the collision (0.02 rad = 5 mm at 0.25 m); also how far stop_and_resume yields to a push [rad] [0.0001, 0.5]
    retract_distance: 0.02
    # retract: at this speed (0.1 rad/s = 25 mm/s at 0.25 m; at most contact_speed_max); also the back-off of a force_max stop [rad/s] [0.001, 1]
    retract_speed: 0.1
    # stop_and_resume: the small force held against the obstacle [Nm] [0, 10]
    stop_force: 0.3
    # lowest position command [rad] [-6.28319, 6.28319], read-only at run time
    q_min: -3.141592653589793
    # highest position command [rad] [-6.28319, 6.28319], read-only at run time
    q_max: 3.141592653589793
    # command velocity limit [rad/s] [0.001, 100], read-only at run time
    v_max: 1.0
    # command step limit per cycle [rad] [1e-06, 1], read-only at run time
    step_max: 0.004
    # largest desired force accepted (larger is clamped) [Nm] [0, 1000], read-only at run time
    fd_max: 20.0
    # force error beyond which the joint gives up and holds [Nm] [0.001, 1000], read-only at run time
    ef_max: 10.0
    # how long ef_max may be exceeded before holding [s] [0, 10], read-only at run time
    ef_max_time: 0.2
    # having given up, the command backs away from the surface at this speed while the force exceeds Fd, then holds [rad/s] [0.0001, 1], read-only at run time
    backoff_speed: 0.05
    # extra travel allowed after contact is lost [rad] [0, 1], read-only at run time
    release_travel: 0.02
    # hard limit: a measured external torque above this stops whatever collision_reaction says (backing off while above), collided until ~/reset (25 Nm = 100 N at 0.25 m: README "Collisions", ISO/TS 15066) [Nm] [0.1, 1000], read-only at run time
    force_max: 25.0
    # hard limit: a link speed above this in contact stops whatever collision_reaction says, collided until ~/reset (0.4 rad/s = 0.1 m/s at 0.25 m) [rad/s] [0.001, 100], read-only at run time
    contact_speed_max: 0.4
    # inputs older than this hold the joint [s] [0.001, 10], read-only at run time
    watchdog_timeout: 0.01
    # after a stale input returns from a gap longer than restart_gap, keep holding this long (stamp time) so a restarted observer settles first [s] [0, 10], read-only at run time
    resume_settle: 0.3
    # a gap of the inputs longer than this (stamp time) is taken for an observer restart: after it the hold lasts resume_settle and the hold's model of the estimate's lag restarts; after a shorter one (a late or lost message) the controller resumes at once. The observer's max_gap: not longer [s] [0, 10], read-only at run time
    restart_gap: 0.05
    # a desired force older than this ramps to zero [s] [0.01, 1000], read-only at run time
    desired_force_timeout: 2.0
    # nominal joint_states period, for the stability checks [s] [1e-05, 1], read-only at run time
    expected_period: 0.002
