# Defaults of the drive_bridge node (generated from its schema by
# tools/gen_config.py; test/test_config.py checks the two agree).
drive_bridge:
  ros__parameters:
    # one name per drive, in node_ids order, read-only at run time
    joint_names: ["joint1"]
    # python-can interface: socketcan on a robot; virtual, udp_multicast for tests, read-only at run time
    interface: 'socketcan'
    # python-can channel (can0; a name for virtual; a multicast group for udp_multicast), read-only at run time
    channel: 'can0'
    # CAN bit rate (SocketCAN: set by ip link) [bit/s] [10000, 1e+06], read-only at run time
    bitrate: 1000000
    # CANopen node id of each joint drive [1, 127], read-only at run time
    node_ids: [1]
    # the drives' EDS/DCF file ('' = the package's simulated drive), read-only at run time
    eds: ''
    # SYNC period, also written to 0x60C2 (the paper: 2 ms) [s] [0.00025, 0.1], read-only at run time
    sync_period: 0.002
    # producer heartbeat time written to 0x1017 [s] [0.001, 10], read-only at run time
    heartbeat_period: 0.05
    # no heartbeat for this long: the joint is lost [s] [0.002, 60], read-only at run time
    heartbeat_timeout: 0.2
    # SDO response timeout at bring-up [s] [0.01, 10], read-only at run time
    sdo_timeout: 0.3
    # motor encoder increments per motor revolution (position units of 0x6064, 0x607A), per joint [1, 2.14748e+09], read-only at run time
    motor_cpr: [131072]
    # link encoder increments per revolution (0x60E4:1), per joint [1, 2.14748e+09], read-only at run time
    link_cpr: [2097152]
    # gear ratio N (motor turns per link turn), per joint [0.001, 10000], read-only at run time
    gear_ratio: [100.0]
    # rated motor torque 0x6076 (0x6077 is in 1/1000 of it), per joint [Nm] [1e-06, 10000], read-only at run time
    rated_torque: [0.4]
    # +1, or -1 when the drive counts the other way, per joint [-1, 1], read-only at run time
    polarity: [1]
    # motor increments at link angle 0, per joint [-2.14748e+09, 2.14748e+09], read-only at run time
    motor_offset: [0]
    # link increments at link angle 0, per joint [-2.14748e+09, 2.14748e+09], read-only at run time
    link_offset: [0]
    # K_t of the dual_encoder joint torque, per joint [Nm/rad] [1, 1e+08], read-only at run time
    transmission_stiffness: [10000.0]
    # effort: dual_encoder = K_t (theta / N - q); torque_actual = 0x6077 scaled (one of: dual_encoder, torque_actual), read-only at run time
    effort_source: 'dual_encoder'
    # lowest target position (envelope), per joint [rad] [-6.28319, 6.28319], read-only at run time
    q_min: [-3.141592653589793]
    # highest target position (envelope), per joint [rad] [-6.28319, 6.28319], read-only at run time
    q_max: [3.141592653589793]
    # largest target change per SYNC (envelope; 1 rad/s at 2 ms) [rad] [1e-06, 0.1], read-only at run time
    max_step: 0.002
    # no command for this long: hold the position and say so [s] [0.001, 60], read-only at run time
    command_timeout: 0.1
