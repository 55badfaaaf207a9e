"""``landerd bench tracker [--json]``: the platform predictor's error ``--ahead`` s ahead, the
constant-velocity model, constant acceleration and the straight / turn / manoeuvre IMM, over
the motions of :mod:`landerd.bench.tracker`."""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ahead", type=float, default=1.0, help="s, prediction horizon")
    parser.add_argument("--noise", type=float, default=0.001, help="m, position noise std")
    parser.add_argument("--json", action="store_true")


def main(args: argparse.Namespace) -> int:
    from landerd.bench.tracker import MOTIONS, prediction_errors
    from landerd.config import EstimatorConfig

    rows = []
    for model in ("cv", "ca", "imm"):
        cfg = dataclasses.replace(EstimatorConfig(), platform_model=model)
        for name, track in MOTIONS.items():
            e = prediction_errors(cfg, track, ahead=args.ahead, noise=args.noise)
            rows.append(
                {
                    "model": model,
                    "motion": name,
                    "mean_cm": round(100 * float(e.mean()), 2),
                    "p95_cm": round(100 * float(np.percentile(e, 95)), 2),
                    "max_cm": round(100 * float(e.max()), 2),
                }
            )
    if args.json:
        print(json.dumps({"ahead_s": args.ahead, "rows": rows}))
    else:
        print(
            f"platform prediction error {args.ahead:.1f} s ahead, noise {args.noise * 1e3:.1f} mm"
        )
        print(f"{'model':5} {'motion':16} {'mean cm':>8} {'p95 cm':>8} {'max cm':>8}")
        for r in rows:
            print(
                f"{r['model']:5} {r['motion']:16} {r['mean_cm']:8.2f} {r['p95_cm']:8.2f} "
                f"{r['max_cm']:8.2f}"
            )
    return 0
