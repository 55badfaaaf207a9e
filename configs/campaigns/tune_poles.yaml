# A tuning set for the poles: tune2.yaml's dispersions with two or three poles on every run,
# standing on the way (offset within 0.3 m of the line to the deck) and a deck that moves at
# 1.5-2.5 m/s, so the drone chases it past them. Its own seed (31416), 200 runs. The envelope's
# collisions (runs 102, 728, 735: APPROACH at speed near poles) are about 1 in 270 runs there,
# too rare for tune2 to tell two fixes apart; here they are not. Numbers that touch the
# barrier, the route or the thrust bounds are chosen here and on tune2, never on envelope.yaml.
name: tune_poles
seed: 31416
runs: 200
scenarios: [moving, circle, waypoints, random]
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
  platform.motion.speed: {uniform: [1.5, 2.5]}
  drone.start: {box: [[-1.5, -1.5, 0], [1.5, 1.5, 0]]}
  drone.yaw: {uniform: [-3.14159, 3.14159]}
  obstacles: {poles: {count: [2, 3], radius: [0.1, 0.3], along: [0.25, 0.75], offset: [-0.3, 0.3]}}
  config.daemon.rate_hz: {choice: [10, 20]}
