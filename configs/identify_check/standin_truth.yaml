# landerd identify --truth static: the stand-in's own loop constants
controller:
  model: loop
  loop:
    rate_tau:
    - 0.0521
    - 0.0521
    - 0.0644
    rate_accel_max:
    - 19.2
    - 19.2
    - 3.572
