# The stand-in's own loop constants (landerd/sim/loop_truth.py on the static scenario: the
# loop model fitted to its noise-free truth rates under the IDENTIFY doublets; roll/pitch
# acceleration not excited at those amplitudes: ATC_ACCEL_R/P_MAX). The "true values" config of
# landerd identify's landing check.
controller:
  model: loop
  loop:
    rate_tau: [0.0521, 0.0521, 0.0679]
    rate_accel_max: [19.2, 19.2, 4.075]
