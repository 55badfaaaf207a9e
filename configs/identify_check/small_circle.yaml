# landerd identify's landing check (not a report set): a tighter, slower circle than the
# built-in, seen from a yawed start.
name: small_circle
description: platform on a 2 m circle at 0.7 m/s, drone starting yawed 0.5 rad
seed: 42
time_limit: 60.0
drone: {start: [0.5, -0.5, 0.0], yaw: 0.5}
platform:
  deck: {size: [0.8, 0.8], height: 0.25}
  motion: {type: circle, center: [0.0, 0.0], radius: 2.0, speed: 0.7}
obstacles: []
wind: {mean: [0.0, 0.0, 0.0], gust_std: 0.1}
mocap: {rate: 100, latency: 0.015, position_std: 0.001, attitude_std: 0.005, dropouts: []}
truth: {mass_scale: 0.98, thrust_scale: 1.02, inertia_scale: 0.9}
operator: {arm: 0.5, land: 7.0}
