"""``landerd report``: a recorded flight (MCAP) as the paper's figures and a summary.

:mod:`~landerd.report.load` reads a flight file (complete or torn) into arrays,
:mod:`~landerd.report.figures` draws it, :mod:`~landerd.report.summary` computes the numbers,
:mod:`~landerd.report.bench_chart` draws ``landerd bench landing --plot``. Nothing here needs
the daemon running; ``foxglove_layout.json`` opens the same file in Foxglove.
"""
