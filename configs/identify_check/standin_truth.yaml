# (the bench of the landing check ran this file; `landerd identify --truth static` now gives yaw
# 0.0688 s / 3.62 rad/s^2: the small yaw doublets were added to the schedule after it)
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
