# landerd identify flight-20261216T203531.mcap: mcap flight-20261216T203531.mcap
vehicle:
  hover_throttle: 0.5002
controller:
  model: loop
  loop:
    rate_tau:
    - 0.0489
    - 0.0424
    - 0.0918
    rate_accel_max:
    - 9.981
    - 9.978
    - 3.708
