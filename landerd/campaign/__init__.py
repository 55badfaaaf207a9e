"""Campaigns: many dispersed landings in simulated time, on local cores or a Dask cluster.

A campaign file (:mod:`.spec`) names scenarios and a law for each dispersed value; run ``i`` is
decided by ``(campaign seed, i)`` alone (:mod:`.draw`), flown by :mod:`.engine` on Dask
workers, appended to ``OUT/runs.jsonl`` as it finishes (:mod:`.store`), and summed up into a
verdict (:mod:`.verdict`) with figures (:mod:`.figures`). :mod:`.replay` re-flies one run into
an MCAP flight file. ``landerd campaign`` is :mod:`.cli`.
"""
