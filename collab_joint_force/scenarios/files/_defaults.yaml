# Merged under every scenario (scenarios/spec.py): `nodes`, `sensor` and `environment` key by
# key, anything else only where a scenario leaves it out.
seed: 0
q0: 0.296                  # rad: 4 mrad (1 mm at the link end) before the surface
controller: true
# free motion toward the surface at 0.01 rad/s (2.5 mm/s at the link end), stopping 2.5 mm in
reference: {type: ramp, start: 0.0, initial: 0.296, slope: 0.01, end: 1.4}
environment: {surface_position: 0.3, damping: 0.0, side: 1}
sensor:                    # torque noise and quantization on, the dual-encoder joint torque
  effort_source: joint_torque
  effort_noise_std: 0.01   # Nm
  motor_encoder_bits: 17
  link_encoder_bits: 21
nodes:
  sim_bridge:
    # s of wall time: in lockstep a command is never lost in-process, so only a stalled
    # machine could make the bridge step without one (and the run no longer repeat exactly)
    lockstep_timeout: 5.0
  observer:
    collision_threshold: 0.08   # Nm: contact flag for force tracking (below the smallest Fd)
    friction_compensation: true
    friction_coulomb: 0.055     # the simulated link friction (0.05 Nm, 0.02 Nm s/rad) + 10 %
    friction_viscous: 0.022
  impedance_controller:         # the same gains on every surface: the node defaults, but
    # the watchdog's wall-clock check (no joint state for 2 x this + 50 ms of wall time) is
    # meaningless on simulated time: simulated time stops while the machine is busy, and a
    # loaded 2-core machine stalls a process for 70 ms now and then. Its stamp-time check
    # (the estimate lagging the joint states) is unaffected and never fires in lockstep.
    watchdog_timeout: 1.0
# ours: the shipped variable impedance law with its defaults. The baseline: the constant
# impedance law of Jung, Hsia, Bonitz / Seraji (the paper's ref. [16]) with the same M, B and no
# lag compensation, as the controller's bench runs it. Its fixed gains are only stable below
# about 1.1e4 N/m (k_env_max: the node refuses to start when told the surface may be stiffer);
# it is declared for 1e4 N/m and run on every surface anyway, the stiff one included: the
# environment is unknown to both laws, and what happens there is part of the comparison.
variants:
  adaptive: {impedance_controller: {law: adaptive}}
  # collision_reaction ignore: the controller's expectation (what the collision residual is
  # taken against) models the shipped law's contact loop, not the baseline's; the baseline is
  # compared as a force law, its collisions scored but not reacted to
  constant: {impedance_controller: {law: constant, lag_comp: none, k_env_max: 10000.0,
                                    collision_reaction: ignore}}
ours: adaptive
baseline: constant
