# Defaults of the observer node (generated from its schema by
# tools/gen_config.py; test/test_config.py checks the two agree).
observer:
  ros__parameters:
    # joints to observe, matched by name, read-only at run time
    joint_names: ["joint1"]
    # rigid-body model of the links (urdf: any serial arm, from robot_description or urdf_path) (one of: single_joint, two_link, urdf), read-only at run time
    model: 'single_joint'
    # URDF text of the arm (model urdf: the string robot_state_publisher takes), read-only at run time
    robot_description: ''
    # URDF file of the arm (model urdf, read when robot_description is empty), read-only at run time
    urdf_path: ''
    # end-effector frame of the URDF (model urdf; empty: the URDF's last link), read-only at run time
    ee_frame: ''
    # payload carried beyond the last joint (model urdf; ~/identify sets it) [kg] [0, 100]
    ee_payload_mass: 0.0
    # the payload's centre of mass in the last joint's frame (model urdf; ~/identify sets it) [m]
    ee_payload_com: [0.0, 0.0, 0.0]
    # load at the link end (single_joint; ~/identify sets it) [kg] [0, 100]
    load_mass: 1.5
    # link length (single_joint) [m] [0.01, 5], read-only at run time
    link_length: 0.25
    # link inertia beside the point load (plus reflected motor inertia when effort is motor torque) [kg m^2] [0, 100], read-only at run time
    inertia_extra: 0.0
    # observer order: 2 = paper eqs. 5-7, 1 = De Luca first order [1, 2]
    order: 2
    # second-order gain: wn = sqrt(Ka) [1/s^2] [0.001, 1e+07]
    Ka: 2000.0
    # second-order damping gain: zeta = Kb sqrt(Ka) / 2 [s] [1e-06, 10]
    Kb: 0.045
    # first-order gain (bandwidth) [1/s] [0.001, 10000]
    K1: 50.0
    # contact when |estimate| exceeds this, collision when |estimate - expected_torque| does (one-sided in contact) [Nm] [0.0001, 1000]
    collision_threshold: 0.3
    # contact released below this fraction of the threshold [0.01, 1]
    release_ratio: 0.5
    # time above threshold before contact is flagged [s] [0, 1]
    min_duration: 0.004
    # subtract the friction model from the estimate
    friction_compensation: true
    # Coulomb friction of the model [Nm] [0, 100]
    friction_coulomb: 0.0
    # viscous friction of the model [Nm s/rad] [0, 100]
    friction_viscous: 0.0
    # velocity of the smooth sign tanh(v / v_eps) [rad/s] [1e-06, 10]
    friction_v_eps: 0.01
    # re-zero the estimate with this time constant while no contact is flagged (0 = off); refused when it would hide a bias_contact_rate ramp [s] [0, 10000]
    bias_time_constant: 0.0
    # slowest contact build-up the bias re-zero must not hide (the 5 Nm/s ramp of paper eq. 15) [Nm/s] [0.001, 10000]
    bias_contact_rate: 5.0
    # most the bias re-zero may delay the detection of a bias_contact_rate ramp [s] [0.0001, 1]
    bias_max_delay: 0.015
    # step of the effort reading; the bridges also state theirs on the torque_resolution topic, and the larger of the two counts: collision_threshold must be at least 2 x it (0 = take the bridge's) [Nm] [0, 100]
    torque_resolution: 0.0
    # take the bridge's torque_resolution topic into the resolution check (false: only the torque_resolution parameter counts, to measure what quantization does)
    use_bridge_resolution: true
    # free motion kept for ~/identify [s] [0.5, 60]
    identify_window: 5.0
    # ~/identify needs this much motion in the window [s] [0.1, 60]
    identify_min_time: 2.0
    # ... over this range on every joint, in both directions (also the motion a held flag needs before it is fitted) [rad] [0.001, 6.3]
    identify_min_range: 0.2
    # adapt load_mass and friction continuously while no contact is flagged (or a held flag fits the model error)
    identify_continuous: false
    # memory of the continuous adaptation [s] [1, 10000]
    identify_time_constant: 20.0
    # a contact flag held this long in motion is fitted against the model (diagnostics report a model error) [s] [0.1, 60]
    model_error_hold: 1.0
    # nominal joint_states period, for the gain checks [s] [1e-05, 1], read-only at run time
    expected_period: 0.002
    # a longer gap between stamps resets the observer [s] [0.0001, 10]
    max_gap: 0.05
    # steady publishing rate of the contact flag (and of the collision state while one is active) [Hz] [0.1, 1000], read-only at run time
    contact_rate: 10.0
    # an expected_torque this far (stamp time) behind the joint state is stale: the collision residual falls back to the estimate itself [s] [0.0001, 10]
    expected_timeout: 0.25
    # along an intended contact, a residual building up slower than this is followed as the surface (moving, stiffening), faster is a collision (0 = off) [Nm/s] [0, 10000]
    collision_drift_rate: 6.0
