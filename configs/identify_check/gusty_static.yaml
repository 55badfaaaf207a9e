# landerd identify's landing check (not a report set): a static deck in gusts.
name: gusty_static
description: static platform 2.5 m away in a 0.8 m/s wind with 0.4 m/s gusts
seed: 43
time_limit: 60.0
drone: {start: [0.0, 0.0, 0.0], yaw: 0.0}
platform:
  deck: {size: [0.8, 0.8], height: 0.3}
  motion: {type: static, start: [-1.5, 2.0]}
obstacles: []
wind: {mean: [-0.5, 0.6, 0.0], gust_std: 0.4}
mocap: {rate: 100, latency: 0.01, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 1.03, thrust_scale: 0.97, inertia_scale: 1.0}
operator: {arm: 0.5, land: 7.0}
