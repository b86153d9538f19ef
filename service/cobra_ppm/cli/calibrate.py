"""``cobra-ppm calibrate``: estimate the noise model from paired recordings (Table I).

    cobra-ppm calibrate measurement PAIRS.csv [--json] [--out noise.json]
    cobra-ppm calibrate placement   PAIRS.csv [--json] [--out noise.json]
    cobra-ppm calibrate simulate measurement --pairs 200 --seed 0 --out pairs.csv

Measurement recordings have the columns true_x,true_y,true_z,measured_x,measured_y,
measured_z; placement recordings commanded_x..z and achieved_x..z (metres; other
columns are ignored). The command prints per-axis mean and σ with bootstrap 95 %
intervals and a normality test per axis, as a table or (``--json``) an object with
"mean", "sigma", "sigma_interval", "mean_interval" and "normality". ``--out`` writes
(or updates) a noise file for the server: ``COBRA_NOISE_FILE=noise.json cobra-ppm
serve``; a request's own ``noise`` still overrides it. ``simulate`` writes a
recording drawn with Table I noise, to try the chain end to end.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def _table(report: dict[str, Any]) -> str:
    lines = [
        f"{report['kind']} error from {report['pairs']} pairs ({report['source']}), "
        f"{report['interval_level']:.0%} bootstrap intervals, mm",
        f"{'axis':<5}{'mean':>9}{'mean interval':>22}{'sigma':>9}{'sigma interval':>22}"
        f"{'normal? p':>12}",
    ]
    for a, axis in enumerate(("x", "y", "z")):
        m_lo, m_hi = report["mean_interval"][a]
        s_lo, s_hi = report["sigma_interval"][a]
        p = report["normality"][a]["p_value"]
        lines.append(
            f"{axis:<5}{1e3 * report['mean'][a]:>9.3f}"
            f"{f'[{1e3 * m_lo:.3f}, {1e3 * m_hi:.3f}]':>22}"
            f"{1e3 * report['sigma'][a]:>9.3f}"
            f"{f'[{1e3 * s_lo:.3f}, {1e3 * s_hi:.3f}]':>22}"
            f"{p:>12.3g}"
        )
    lines.append("normality: D'Agostino-Pearson K²; a small p (< 0.05) says not Gaussian")
    return "\n".join(lines)


def _calibrate(args: argparse.Namespace) -> int:
    from cobra_ppm.core.calibration import CalibrationError, calibrate_file, write_noise_file

    try:
        report = calibrate_file(args.pairs, args.kind, resamples=args.resamples, seed=args.seed)
        if args.out is not None:
            write_noise_file(args.out, report)
    except CalibrationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        print()
    else:
        print(_table(report))
    if args.out is not None:
        print(f"wrote {args.out} (serve with COBRA_NOISE_FILE={args.out})", file=sys.stderr)
    return EXIT_OK


def _simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from cobra_ppm.core.calibration import column_names
    from cobra_ppm.evaluation.noise import simulated_pairs

    reference, observed = simulated_pairs(args.kind, args.pairs, np.random.default_rng(args.seed))
    ref_cols, obs_cols = column_names(args.kind)
    with args.out.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(ref_cols + obs_cols)
        for r, o in zip(reference, observed, strict=True):
            writer.writerow([f"{v:.6f}" for v in (*r, *o)])
    print(f"wrote {args.pairs} {args.kind} pairs to {args.out}", file=sys.stderr)
    return EXIT_OK


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "calibrate",
        help="estimate measurement or placement noise from paired recordings",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    kinds = parser.add_subparsers(dest="kind_or_simulate", required=True, metavar="KIND")
    for kind in ("measurement", "placement"):
        sub = kinds.add_parser(kind, help=f"calibrate {kind} noise from a CSV of pairs")
        sub.add_argument("pairs", type=Path, metavar="PAIRS.csv")
        sub.add_argument("--json", action="store_true", help="print JSON instead of a table")
        sub.add_argument("--out", type=Path, help="write (or update) this noise file")
        sub.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples")
        sub.add_argument("--seed", type=int, default=0, help="bootstrap seed")
        sub.set_defaults(func=_calibrate, kind=kind)
    simulate = kinds.add_parser("simulate", help="write a recording drawn with Table I noise")
    simulate.add_argument("kind", choices=("measurement", "placement"))
    simulate.add_argument("--pairs", type=int, default=200)
    simulate.add_argument("--seed", type=int, default=0)
    simulate.add_argument("--out", type=Path, required=True, help="CSV to write")
    simulate.set_defaults(func=_simulate)
