name: random
description: platform pushed by hand, a random walk of heading and speed around 0.7 m/s
seed: 7
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: random, start: [2.0, -1.0], velocity: [0.0, 1.0], speed: 0.7, turn_std: 0.5,
           speed_std: 0.15}
obstacles: []
wind: {mean: [0.0, 0.0, 0.0], gust_std: 0.0}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
operator: {arm: 0.5, land: 7.0}
