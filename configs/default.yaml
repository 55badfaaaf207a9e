# landerd default configuration. Every key is listed; a file may give any subset.
# Units SI, angles rad, times s. `landerd check-config FILE` validates a file.
# Regenerate after adding a field: python -m landerd.config --write-default
vehicle:
  mass: 1.5
  arm_lx: 0.16
  arm_ly: 0.16
  inertia: [0.0152, 0.0152, 0.0272]
  rotor_radius: 0.127
  k_t: 0.016
  thrust_min: 0.0
  thrust_max: 8.0
  radius: 0.25
  hover_throttle: 0.39
  gear_height: 0.08
  ground_effect_floor: 0.06
  drag: [0.29, 0.29, 0.0]
controller:
  horizon_steps: 10
  dt: 0.1
  solver: rti
  q: [20, 20, 30, 4, 4, 6, 1, 1, 1, 0.2, 0.2, 0.2]
  r: [0.5, 0.5, 0.5, 0.5]
  q_terminal: [60, 60, 80, 10, 10, 12, 2, 2, 2, 0.4, 0.4, 0.4]
  lambdas: [0.0, 0.0, 0.0]
  gamma: 0.4
  safety_margin: 0.3
  cbf_buffer: 0.26
  cbf_braking: 3.0
  max_obstacles: 4
  cbf: soft
  guard_buffer: 0.1
  guard_horizon: 2.0
  guard_delay: 0.0
  slack_l1: 10000.0
  slack_l2: 1000.0
  height_slack_scale: 1.0
  slack_decay: 1.0
  max_iter: 100
  tolerance: 1.0e-06
  codegen: true
  cold_start_budget: 0.025
  rti_steps: 1
  model: loop
  loop:
    rate_tau: [0.075, 0.075, 0.25]
    rate_accel_max: [19.2, 19.2, 4.71]
    r: [0.125, 2.0, 2.0, 2.0]
  bounds: {tilt_max: 0.6, rate_max: 1.0, speed_max: 4.0, thrust_floor: 0.5, thrust_ceiling: 0.8, z_min: -0.5,
    z_max: 20.0}
estimator:
  pose_latency: 0.0
  pose_std: 0.002
  attitude_std: 0.005
  accel_noise: 0.5
  attitude_rate_noise: 20.0
  velocity_init_std: 1.0
  pose_max_speed: 15.0
  pose_max_accel: 30.0
  pose_gate: 0.1
  pose_max_rate: 20.0
  pose_future_tolerance: 0.05
  pose_max_abs: 10000.0
  pose_reset_after: 20
  rates_max_age: 0.1
  reacquire_gap: 0.15
  reacquire_hold: 0.5
  control_delay: 0.0
  disturbance_model: thrust_scale
  disturbance_noise: 1.0
  disturbance_init_std: 1.0
  disturbance_max: 4.0
  learn_min_height: 0.1
  imu_drag: false
  imu_drag_tau: 0.05
  platform_model: imm
  platform_std: 0.002
  platform_accel_tau: 0.0
  platform_accel_noise: 0.01
  platform_jerk_noise: 0.02
  platform_imm_accel_noise: 0.01
  platform_manoeuvre_noise: 1.0
  platform_turn_noise: 0.02
  platform_wander_noise: 0.5
  platform_wander_tau: 1.0
  platform_mode_switch: 0.5
  platform_check_ahead: 0.5
  platform_check_window: 1.0
  platform_max_speed: 5.0
  platform_gate: 0.1
  platform_max_accel: 5.0
  platform_offset: [0.0, 0.0, 0.0]
mission:
  hold_altitude: 1.5
  ground_z: 0.0
  arm_timeout: 5.0
  arm_retry_time: 20.0
  arm_retry_interval: 2.0
  guided_modes: [GUIDED]
  takeoff_climb_rate: 0.6
  takeoff_tolerance: 0.1
  approach_height: 1.0
  approach_speed: 1.0
  approach_radius: 0.3
  approach_height_tolerance: 0.25
  track_tolerance: 0.06
  plan_floor_height: 0.4
  track_speed_tolerance: 0.25
  track_dwell: 0.5
  commit: predicted
  commit_error: 0.14
  track_lost_distance: 0.8
  descent_rate: 0.35
  descent_undershoot: 0.15
  descent_abort_distance: 0.25
  descent_retracks: 3
  descent_gate_height: 0.15
  touchdown_height: 0.02
  touchdown_max_age: 0.1
  touchdown_radius: 0.03
  touchdown_patience: 4.0
  touchdown_radius_late: 0.05
  touchdown_radius_erratic: 0.1
  touchdown_patience_erratic: 4.0
  touchdown_settle: 0.5
  deck_radius: 0.3
  abort_tolerance: 0.15
  pose_coast_age: 0.15
  pose_abort_age: 0.5
  pose_failsafe_age: 1.5
  platform_lost_age: 0.3
  reland_attempts: 2
  reland_delay: 1.0
  solver_failures_abort: 3
  shifted_plan_max_age: 0.5
  route_clearance: 0.15
  reference_lead: 0.3
  reference_accel: 3.0
  reference_bandwidth: 3.0
  feedforward_tilt_max: 0.3
  track_lambdas: [20.0, 20.0, 0.0]
  descend_lambdas: [40.0, 40.0, 0.0]
  fallback_kp: 2.0
  fallback_kd: 2.5
  fallback_attitude_gain: 6.0
  fallback_yaw_gain: 2.0
  fallback_tilt_max: 0.35
  fallback_speed_max: 1.0
  identify_rate_step: 0.4
  identify_yaw_step: 0.6
  identify_step_time: 0.5
  identify_thrust_step: 0.15
  identify_max_offset: 0.6
  identify_max_tilt: 0.4
mavlink: {url: 'udpin:127.0.0.1:14550', source_system: 1, source_component: 191, target_system: 1, target_component: 1,
  heartbeat_hz: 1.0, health_timeout: 1.5, link_timeout: 3.0, guid_timeout: 0.5, hold_mode: BRAKE, origin_lat: -35.363262,
  origin_lon: 149.165237, origin_alt: 584.0, send_origin: true, signing_key_file: '', signing_link_id: 0,
  attitude_hz: 50.0, imu_hz: 50.0, local_position_hz: 20.0, extended_sys_state_hz: 5.0, sys_status_hz: 2.0,
  ekf_status_hz: 2.0, command_timeout: 1.0, command_retries: 3, param_timeout: 1.0, param_retries: 3}
vicon:
  bind: 0.0.0.0
  port: 51001
  allowed_sources: []
  drone_name: drone
  platform_name: platform
  obstacle_names: []
  obstacle_radii: []
  latency: 0.0
  rotation: xyz_static
recorder:
  log_dir: /var/log/landerd
  queue_size: 4096
  flush_interval: 0.5
  fsync: true
  compression: zstd
  platform_size: [0.6, 0.6, 0.05]
  obstacle_height: 2.0
daemon: {rate_hz: 10.0, socket: /run/landerd/control.sock, solve_budget: 0.6, worker_start_timeout: 120.0,
  shutdown_mode: land, odometry_rate_hz: 40.0, pose_timeout: 0.3, max_tick_lag: 2.0, shutdown_odometry: 6.0}
foxglove: {enabled: false, host: 127.0.0.1, port: 8765, backlog: 2000, max_clients: 4}
