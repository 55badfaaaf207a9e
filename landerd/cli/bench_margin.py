"""``landerd bench margin CAMPAIGN [--runs N] [--jobs J] [--json]``: flies the campaign's first
runs and prints the tracking error near the poles and the ``controller.cbf_buffer`` it asks
(the derivation is :mod:`landerd.campaign.margin`'s). Measure on a tuning campaign, report on
another."""

from __future__ import annotations

import argparse
import json
import os
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("campaign", help="campaign file (YAML)")
    parser.add_argument("--runs", type=int, default=None, help="runs (default: the file's)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes")
    parser.add_argument("--json", action="store_true")


def main(args: argparse.Namespace) -> int:
    from landerd.campaign.margin import measure, required_buffer
    from landerd.campaign.spec import load_campaign
    from landerd.config import ConfigError

    try:
        campaign = load_campaign(args.campaign)
    except (ConfigError, OSError) as exc:
        print(f"landerd bench margin: {exc}", file=sys.stderr)
        return 2
    runs = campaign.runs if args.runs is None else args.runs
    if runs < 1 or args.jobs < 1:
        print("landerd bench margin: --runs and --jobs must be >= 1", file=sys.stderr)
        return 2
    print(f"flying {runs} runs of {campaign.name} on {args.jobs} processes", file=sys.stderr)
    results = measure(campaign, runs, args.jobs)
    k = campaign.config.controller
    out = required_buffer(results)
    out |= {"campaign": campaign.name, "seed": campaign.seed, "runs": runs}
    out["cbf_buffer_m"] = k.cbf_buffer
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"campaign {campaign.name} (seed {campaign.seed}), {runs} runs, ticks near a pole")
    print(
        f"estimate - truth: {out['eps_ticks']} ticks, p99 {100 * out['eps_p99_m']:.2f} cm, "
        f"max {100 * out['eps_max_m']:.2f} cm"
    )
    for rate, r in out["rates"].items():
        print(
            f"{rate:>3} Hz: {r['ticks']} ticks, one-tick plan error p99 "
            f"{100 * r['delta_p99_m']:.2f} cm, max {100 * r['delta_max_m']:.2f} cm, toward a "
            f"pole summed with the barrier's decay max {100 * r['worst_sum_m']:.2f} cm "
            f"-> buffer {100 * r['buffer_m']:.2f} cm"
        )
    for w in out["worst_runs"]:
        print(
            f"  run {w['run']:5d} ({w['rate_hz']:g} Hz): toward a pole {100 * w['worst_sum_m']:.2f}"
            f" cm, estimate {100 * w['eps_max_m']:.2f} cm off"
        )
    print(
        f"required controller.cbf_buffer {100 * out['required_buffer_m']:.2f} cm "
        f"(configured {100 * k.cbf_buffer:.2f} cm)"
    )
    return 0
