name: gusts
description: platform at 1 m/s in a 1.2 m/s mean wind with 0.5 m/s gusts
seed: 8
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: line, start: [-5.0, 2.5], velocity: [1.0, 0.0]}
obstacles: []
wind: {mean: [1.0, -0.6, 0.0], gust_std: 0.5}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
operator: {arm: 0.5, land: 7.0}
