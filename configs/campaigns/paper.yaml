# The four scenarios of the paper's Table I, lightly dispersed: the airframe a little off the
# controller's model, mocap latency about the paper's, a breeze, the drone's start within
# half a metre. What the paper claims, flown many times instead of once.
name: paper
seed: 1
runs: 200
scenarios: [paper]
dispersions:
  # the operator arms 1-3 s after start (at 0.5 s, before the stand-in's EKF has settled on
  # mocap, the arm is refused when the mocap latency is over ~15 ms)
  operator.arm: {uniform: [1.0, 3.0]}
  truth.mass_scale: {uniform: [0.98, 1.06]}
  truth.thrust_scale: {uniform: [0.95, 1.0]}
  truth.inertia_scale: {uniform: [0.9, 1.1]}
  mocap.latency: {uniform: [0.005, 0.02]}
  wind.mean: {normal: {mean: [0, 0, 0], std: [0.2, 0.2, 0]}}
  wind.gust_std: {uniform: [0.0, 0.2]}
  drone.start: {box: [[-0.5, -0.5, 0], [0.5, 0.5, 0]]}
