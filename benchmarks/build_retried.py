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
"""

from __future__ import annotations

import json
import sys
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
    report = json.loads(Path(sys.argv[1]).read_text())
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
