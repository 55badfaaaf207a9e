# The static obstacle case with ArduPilot's default 20 Hz gyro filter (INS_GYRO_FILTER) in the
# inner rate loop: about 10 ms more lag between a rate setpoint and the torque that tracks it.
name: gyro_filter
description: static platform behind a pole, inner rate loop with a 20 Hz gyro low-pass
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
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0, gyro_filter_hz: 20.0}
operator: {arm: 0.5, land: 7.0}
