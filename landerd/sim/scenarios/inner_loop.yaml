# The static obstacle case with the rate loop's 20 Hz gyro low-pass (INS_GYRO_FILTER): more lag
# between a rate setpoint and its tracking. (The rate-target acceleration limits and the
# attitude-target loop are ArduCopter's and always on: the stand-in's control loops,
# landerd/sim/autopilot_control.py.)
name: inner_loop
description: static platform behind a pole, ArduPilot's 20 Hz gyro filter in the rate loop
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
