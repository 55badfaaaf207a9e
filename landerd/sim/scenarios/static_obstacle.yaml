# Paper, Table I: static platform, an obstacle on the straight path to it.
name: static_obstacle
description: static platform 3 m away, a 0.2 m pole half way
seed: 2
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: static, start: [3.0, 0.0]}
obstacles:
  - {position: [1.5, 0.05], radius: 0.2}
wind: {mean: [0.0, 0.0, 0.0], gust_std: 0.0}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
operator: {arm: 0.5, land: 7.0}
