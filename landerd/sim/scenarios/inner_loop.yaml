# The static obstacle case with ArduCopter's inner loop as configured by default: the 20 Hz
# gyro low-pass (INS_GYRO_FILTER), the rate-target acceleration limits (ATC_ACCEL_R/P/Y_MAX
# 110000 / 110000 / 27000 cdeg/s^2) and the rate target integrated into an attitude target
# held by the angle P loop (ATC_ANG_RLL/PIT/YAW_P 4.5).
name: inner_loop
description: static platform behind a pole, ArduPilot's gyro filter and rate-target accel limits
seed: 11
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: static, start: [3.0, 0.0]}
obstacles:
  - {position: [1.5, 0.05], radius: 0.2}
wind: {mean: [0.0, 0.0, 0.0], gust_std: 0.0}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0, gyro_filter_hz: 20.0,
        rate_accel_max: [19.2, 19.2, 4.7],
        angle_gains: [4.5, 4.5, 4.5]}
operator: {arm: 0.5, land: 7.0}
