"""The counterfactual retry against the plain retry, on the trials that retried (a build.json).

``nba`` and ``nba-cf`` send the same bodies until a level's placed cube falls off (the
same looks, seeds and placement draws), so their trials can differ only after a retry.
Prints how many trials reached a retry under each policy and whether the two share
every step before it; the paired difference at height N on the trials that retried
(Newcombe 95 %) and the discordant count on the others (0 if nothing else differs);
and, on the first retry of each such trial (the same true tower, looks, seed and
placement draw for both), how often the placed cube stood and how far the commanded
actions were apart.

    .venv/bin/python benchmarks/build_retried.py docs/results/build_n3_200/build.json

With ``--expected K`` it also re-examines each first retry without the luck of its one
placement draw (:mod:`cobra_ppm.evaluation.retry_value`): every arm's action (nba,
nba-cf, the two attempts' looks fused, and the counterfactual re-asked with each
``--cf-samples`` S, with ``--seen`` once more with the release position seen, and with
``--rescore OTHER`` another run's nba-cf retries on the same situations)
released K times on the recorded true tower with common placement
draws, and each arm's mean P(stood) against nba's with a 95 % interval:

    .venv/bin/python benchmarks/build_retried.py RUN/build.json --expected 100 \
        --cf-samples 50 400 --workers 2 --out RUN/retry_value.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from cobra_ppm.evaluation.scores import paired_difference


def before_retry(trial: dict[str, Any]) -> list[Any]:
    steps = []
    for step in trial["steps"]:
        if step["attempt"] > 0:
            break
        steps.append((step["action"], step["applied"], step["outcome"]))
    return steps


def first_retry(trial: dict[str, Any]) -> dict[str, Any] | None:
    return next((s for s in trial["steps"] if s["attempt"] > 0), None)


def main(first: str = "nba-cf", second: str = "nba") -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a build.json with nba and nba-cf")
    parser.add_argument("--expected", type=int, default=0, metavar="K", help="placement draws")
    parser.add_argument("--cf-samples", type=int, nargs="*", default=[])
    parser.add_argument("--seen", action="store_true", help="also cf+seen@S: the release seen")
    parser.add_argument(
        "--rescore",
        type=Path,
        default=None,
        metavar="OTHER",
        help="also score OTHER build.json's nba-cf retries, where its nba trials are this run's",
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None, help="write the study's JSON here")
    args = parser.parse_args()
    if (args.cf_samples or args.seen or args.out or args.rescore) and not args.expected:
        parser.error("--cf-samples, --seen, --rescore and --out belong to --expected K")
    if args.seen and not args.cf_samples:
        parser.error("--seen re-asks the counterfactual: give --cf-samples S too")
    report = json.loads(args.run.read_text())
    held = {t["policy"] for t in report["trials"]}
    if second not in held:
        raise SystemExit(f"{args.run}: the run holds no {second} trials")
    if first in held:
        verdicts(report, first, second)
    else:
        print(f"no {first} trials: the verdicts' comparison is skipped")
    if args.expected:
        try:
            expected(report, args)
        except ValueError as error:
            raise SystemExit(f"{args.run}: {error}") from error


def expected(report: dict[str, Any], args: argparse.Namespace) -> None:
    from cobra_ppm.evaluation.retry_value import rescored, study

    extra = {}
    if args.rescore is not None:
        other = json.loads(args.rescore.read_text())
        extra["rescored"] = rescored(report, other, str(args.rescore))
        print(f"rescored: {args.rescore}'s nba-cf retries, on {len(extra['rescored'])} situations")
    found = study(
        report,
        draws=args.expected,
        cf_samples=tuple(args.cf_samples),
        seen=args.seen,
        extra=extra,
        workers=args.workers,
    )
    print(
        f"expected P(stood) of the first retries over {found['draws']} common placement "
        f"draws each ({found['situations']} situations):"
    )
    for arm, value in found["expected_stood"].items():
        line = f"  {arm:>8}: {value:.3f}"
        if f"{arm} - nba" in found["paired"]:
            d = found["paired"][f"{arm} - nba"]
            lo, hi = d["interval"]
            line += f"   {arm} - nba {d['difference']:+.3f} [{lo:+.3f}, {hi:+.3f}]"
        print(line)
    if args.out is not None:
        args.out.write_text(json.dumps(found, indent=1) + "\n")


def verdicts(report: dict[str, Any], first: str, second: str) -> None:
    top = report["settings"]["blocks"]
    by = {p: {t["trial"]: t for t in report["trials"] if t["policy"] == p} for p in (first, second)}
    trials = sorted(by[second])
    retried = {p: {i for i in trials if first_retry(by[p][i])} for p in (first, second)}
    shared = sum(before_retry(by[first][i]) == before_retry(by[second][i]) for i in trials)
    print(
        f"{len(trials)} trials; reached a retry: {first} {len(retried[first])}, "
        f"{second} {len(retried[second])}, both {len(retried[first] & retried[second])}; "
        f"identical before the first retry: {shared}"
    )
    subset = sorted(retried[first] | retried[second])
    rest = [i for i in trials if i not in set(subset)]
    reach = {p: np.array([by[p][i]["height"] >= top for i in subset]) for p in (first, second)}
    d = paired_difference(reach[first], reach[second])
    lo, hi = d["interval"]
    print(
        f"height >= {top} on the {len(subset)} trials that retried: {first} "
        f"{int(reach[first].sum())}, {second} {int(reach[second].sum())}; "
        f"{first} - {second} {d['difference']:+.3f} [{lo:+.3f}, {hi:+.3f}] "
        f"(discordant {d['first_only']} vs {d['second_only']})"
    )
    differ = sum((by[first][i]["height"] >= top) != (by[second][i]["height"] >= top) for i in rest)
    print(f"the other {len(rest)} trials: {differ} differ at height {top}")
    both = [i for i in subset if i in retried[first] and i in retried[second]]
    pairs = [(first_retry(by[first][i]), first_retry(by[second][i])) for i in both]
    if not pairs:
        print("first retries paired: 0")
        return
    stood = [np.array([pair[k]["outcome"] == "stood" for pair in pairs]) for k in (0, 1)]
    r = paired_difference(stood[0], stood[1])
    lo, hi = r["interval"]
    moved = [float(np.hypot(*np.subtract(a["action"], b["action"]))) for a, b in pairs]
    with_prior = sum(a["prior"] for a, _ in pairs)
    print(
        f"first retries paired: {len(pairs)} ({with_prior} with the counterfactual prior); "
        f"stood {first} {int(stood[0].sum())}, {second} {int(stood[1].sum())}: "
        f"{r['difference']:+.3f} [{lo:+.3f}, {hi:+.3f}] (discordant {r['first_only']} vs "
        f"{r['second_only']}); commanded actions apart {np.median(moved) * 1e3:.1f} mm median, "
        f"{np.quantile(moved, 0.9) * 1e3:.1f} mm p90"
    )


if __name__ == "__main__":
    main()
