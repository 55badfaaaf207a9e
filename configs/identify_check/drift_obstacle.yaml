# landerd identify's landing check (not a report set): a slow diagonal platform past a pole in
# a light wind. The identified config against the default one, same seeds.
name: drift_obstacle
description: platform drifting diagonally at 0.4 m/s past a pole, 0.5 m/s wind
seed: 41
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: line, start: [2.5, -1.5], velocity: [0.3, 0.25]}
obstacles:
  - {position: [1.3, -0.6], radius: 0.2}
wind: {mean: [0.4, 0.3, 0.0], gust_std: 0.2}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.05, thrust_scale: 0.96, inertia_scale: 1.1, gyro_filter_hz: 20.0}
operator: {arm: 0.5, land: 7.0}
