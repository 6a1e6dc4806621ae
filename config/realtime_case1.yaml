# The paper's case 1 (Section 4) in a REALTIME loop over DDS, with the paper's own gains
# and boundary layer Delta = [0.01, 0.015]. The plant publishes the state of each instant
# on the wall clock; the controller answers the newest state (mode: realtime), predicts
# the state d periods ahead with its own model, d the delay its command will have
# (measured, at least loop_delay = 1), and schedules the command for t_k + d T; the plant
# (command_input: scheduled) applies it from that period boundary on, never earlier
# (docs/architecture.md, "Timing"). /clock goes out at 100 Hz (clock_decimation 4): nothing
# in the loop computes with it. A period with no fresh command damps the joints
# (stale_damping). Everything else is case 1.
vsa_plant_sim:
  ros__parameters:
    use_sim_time: false
    robot_description_file: package://vsa_control/urdf/two_link_arm.urdf
    joints: [joint1, joint2]
    tool_frame: tool
    mode: realtime
    command_input: scheduled
    clock_decimation: 4
    # the newest command acts while it answers a state at most max_command_delay periods old:
    # 40 (100 ms) rides the controller's own stalls of this machine (up to 75 ms) on the
    # command it sent last (benchmarks/bench_stale_bound.py: a 30-period stall with the tool
    # sliding, max |e_p| 0.37 mm with 40, 7.4 mm with the node's default of 8)
    max_command_delay: 40.0
    # the stale action (a period with no such command, e.g. a longer stall): tau = -b_s q', b_s
    # tuned for this arm and task by benchmarks/bench_stall_fallback.py (zero effort lost the
    # contact's force far more)
    stale_damping: 20.0
    control_period: 0.0025
    physics_steps_per_control: 5
    gravity: [0.0, 0.0, -9.81]
    gui: false
    contact_model: analytic
    surface:
      phi_mean: 1.1780972450961724
      phi_amplitude: -0.39269908169872414
      phi_omega: 1.5707963267948966
      center: [0.0, 0.0]
      k_e: 5000.0
      mu: 0.2
      r_fe: 0.0008
      damping: 0.0
      friction_velocity_eps: 0.005
    initial:
      r_f: -0.0002
      r_p: 0.0
      q_guess: [1.0, -2.0]
    inertia_scale: [1.0]
    joint_viscous_friction: [0.05, 0.05]
    joint_coulomb_friction: [0.1, 0.1]
    disturbance:
      amplitude: [0.2, 0.2]
      frequency: [1.5, 1.5]
    noise:
      qd_std: [0.0]
      qd_bias: [0.0]
      force_std: [0.0]
      force_bias: [0.0]
      seed: 0
vsa_controller:
  ros__parameters:
    use_sim_time: true
    mode: realtime
    robot_description_file: package://vsa_control/urdf/two_link_arm.urdf
    joints: [joint1, joint2]
    tool_frame: tool
    gravity: [0.0, 0.0, -9.81]
    workspace_axes: xy
    model_bodies: [link1, link2, tool]
    inertia_scale: [0.8, 0.8, 0.0]
    inertia_uncertainty: [0.3, 0.3, 1.0]
    sample_time: 0.0025
    K_f_parameterization: diagonal
    surface:
      type: rotating_plane
      phi_mean: 1.1780972450961724
      phi_amplitude: -0.39269908169872414
      phi_omega: 1.5707963267948966
      center: [0.0, 0.0]
    r_pd:
      offset: [0.14]
      amplitude: [-0.14]
      omega: [1.5707963267948966]
      phase: [0.0]
    f_nd:
      offset: [-10.0]
      amplitude: [5.0]
      omega: [3.141592653589793]
      phase: [0.0]
    K_s: [100.0, 100.0]
    epsilon: [1.0, 1.0]
    D_f: [0.02]
    D_p: [20.0]
    Gamma: [0.01]
    Delta: [0.01, 0.015]
    switching: sat
    adaptation: adaptive
    beta_hat_0: [0.002]
    sigma: 0.0
    projection: true
    beta_min: [1.0e-05]
    beta_max: [0.01]
    K_e_hat_mode: constant
    K_e_hat: [500.0]
    delta_Ke: [5000.0]
    mu_max: [0.2]
    joint_viscous_bound: [0.1, 0.1]
    joint_coulomb_bound: [0.2, 0.2]
    disturbance_bound: [0.3, 0.3]
    contact_threshold: 0.2
    wrench_timeout: 0.05
    wrench_wait: 0.0005
    loop_delay: 1
    hold_damping: 2.0
    log_throttle: 1.0
    wait_for_state_subscribers: 0.0
