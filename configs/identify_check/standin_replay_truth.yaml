# the stand-in's own loop constants for the inputs of flight-20261216T203531.mcap (its commands
# replayed on the noise-free stand-in: landerd/sim/loop_truth.standin_replay_truth)
controller:
  model: loop
  loop:
    rate_tau:
    - 0.0468
    - 0.043
    - 0.0775
    rate_accel_max:
    - 10.285
    - 10.279
    - 3.371
