# Paper, Table I: platform moving at 1 m/s, an obstacle on the drone's path to it.
name: moving_obstacle
description: platform crossing ahead at 1 m/s, a 0.2 m pole on the way to it
seed: 4
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: line, start: [-5.0, 2.5], velocity: [1.0, 0.0]}
obstacles:
  - {position: [2.2, 1.15], radius: 0.2}
wind: {mean: [0.0, 0.0, 0.0], gust_std: 0.0}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
operator: {arm: 0.5, land: 7.0}
