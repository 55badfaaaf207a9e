name: waypoints
description: platform on an L-shaped route at 0.8 m/s, turning a sharp corner while the drone tracks it
seed: 12
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: waypoints, points: [[-6.0, 2.5], [3.0, 2.5], [3.0, 40.0]], speed: 0.8}
obstacles: []
wind: {mean: [0.0, 0.0, 0.0], gust_std: 0.0}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
operator: {arm: 0.5, land: 7.0}
