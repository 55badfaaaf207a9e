# The second tuning set: envelope.yaml's dispersions exactly (command delay included, which
# tune.yaml lacks), drawn from its own seed (2718), 300 runs. tune.yaml saturated at 147-148 of
# 150 whatever changed; this one is as hard as the envelope. Every number tuned from issue 14's
# ninth session on is chosen here (or on tune.yaml), never on envelope.yaml (seed 13) or the
# paper four, which are reported.
name: tune2
seed: 2718
runs: 300
scenarios: [static, moving, circle, waypoints, random]
dispersions:
  # the operator arms 1-3 s after start (at 0.5 s, before the stand-in's EKF has settled on
  # mocap, the arm is refused when the mocap latency is over ~15 ms)
  operator.arm: {uniform: [1.0, 3.0]}
  truth.mass_scale: {uniform: [0.92, 1.12]}
  truth.thrust_scale: {uniform: [0.88, 1.02]}
  truth.inertia_scale: {uniform: [0.7, 1.4]}
  truth.motor_tau: {uniform: [0.02, 0.05]}
  # the airframe's own aerodynamics, none of which the controller models (sim/airframe.py)
  truth.ground_effect_body: {uniform: [0.0, 1.2]}
  truth.rotor_drag: {uniform: [0.0, 0.03]}
  truth.motor_scales: {box: [[0.95, 0.95, 0.95, 0.95], [1.05, 1.05, 1.05, 1.05]]}
  # the companion-to-autopilot link's delay (serial at 921600 baud, both schedulers)
  truth.command_delay: {uniform: [0.0, 0.03]}
  mocap.latency: {uniform: [0.005, 0.050]}
  mocap.position_std: {uniform: [0.0005, 0.003]}
  wind.mean: {normal: {mean: [0, 0, 0], std: [0.6, 0.6, 0]}}
  wind.gust_std: {uniform: [0.0, 1.2]}
  platform.motion.speed: {uniform: [0.5, 2.5]}
  drone.start: {box: [[-1.5, -1.5, 0], [1.5, 1.5, 0]]}
  drone.yaw: {uniform: [-3.14159, 3.14159]}
  obstacles: {poles: {count: [0, 3], radius: [0.1, 0.3], along: [0.25, 0.75], offset: [-0.6, 0.6]}}
  config.daemon.rate_hz: {choice: [10, 20]}
