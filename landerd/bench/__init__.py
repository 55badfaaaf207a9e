"""The benches' work: solver, tracker, landing (simulated time and SITL) and daemon timing.

Each bench's command (its flags and its table or JSON) is in :mod:`landerd.cli`.
"""
