"""The adaptive part of ``cobra-ppm bench``: fixed-N vs adaptive on the same towers.

- REST latency of next-best action, fixed-N and adaptive requests interleaved
  (so both see the same machine load), with the PyBullet rollouts each request
  cost (the answer's ``routes``: early stop + full; the screen decides the rest)
  and the candidate-samples it spent;
- decision agreement through the Python API: fixed-N, adaptive (with and without
  an indifference margin) and the budget variant against the fixed-N answer at
  4 × N, per tower: the same stable set, and the chosen action within 3 mm; and
  the stopping error alone: adaptive capped at 4N against fixed-N at 4N on the
  same draws;
- Task 2 (MuJoCo ground truth) with the budget variant beside the fixed-N model,
  the centre baseline and the policy that knows the true tower, on the same towers
  and the same placement-noise draws.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from cobra_ppm.bench.service_bench import Server
from cobra_ppm.bench.workload import percentile
from cobra_ppm.core.adaptive import adaptive_plan, budget_plan
from cobra_ppm.core.types import Tower


def rest_side_by_side(
    runs: dict[str, tuple[Server, bool]],
    towers: list[Tower],
    samples: int,
    first_seed: int = 900,
) -> dict[str, Any]:
    """Next-best action over REST for each run (name -> server, adaptive flag), requests
    interleaved tower by tower (the order rotating), same towers and seeds."""
    import time

    names = list(runs)
    rows: dict[str, dict[str, list[float]]] = {
        name: {"ms": [], "rollouts": [], "screened": [], "candidate_samples": []} for name in names
    }
    clients = {name: httpx.Client(base_url=runs[name][0].http_url, timeout=300) for name in names}
    try:
        for i, tower in enumerate(towers):
            body = {"tower": tower.to_dict(), "samples": samples, "seed": first_seed + i}
            for name in names[i % len(names) :] + names[: i % len(names)]:
                client, adaptive = clients[name], runs[name][1]
                started = time.perf_counter()
                response = client.post("/v1/next-best-action", json={**body, "adaptive": adaptive})
                elapsed = (time.perf_counter() - started) * 1e3
                response.raise_for_status()
                answer = response.json()
                rows[name]["ms"].append(elapsed)
                routes = answer["routes"]
                rows[name]["rollouts"].append(routes["early_stop"] + routes["full"])
                rows[name]["screened"].append(routes["screen"])
                rows[name]["candidate_samples"].append(
                    sum(c["samples"] for c in answer["candidates"])
                )
    finally:
        for client in clients.values():
            client.close()
    out: dict[str, Any] = {}
    for name, row in rows.items():
        out[name] = {
            "n": len(row["ms"]),
            "p50_ms": percentile(row["ms"], 50),
            "p95_ms": percentile(row["ms"], 95),
            "rollouts_per_query": float(np.mean(row["rollouts"])),
            "screened_per_query": float(np.mean(row["screened"])),
            "candidate_samples_per_query": float(np.mean(row["candidate_samples"])),
        }
    for name in names[1:]:
        out[f"p50_ratio_{name}_to_{names[0]}"] = out[name]["p50_ms"] / out[names[0]]["p50_ms"]
    return out


def _distance_mm(a: Any, b: Any) -> float:
    return 1e3 * math.hypot(a.action.x - b.action.x, a.action.y - b.action.y)


def _cells_agreeing(answer: Any, reference: Any) -> float:
    """Fraction of grid cells on the same side of the stable set in both answers."""
    mine, theirs = set(answer.stable_set), set(reference.stable_set)
    cells = range(len(answer.candidates))
    return float(np.mean([(c in mine) == (c in theirs) for c in cells]))


def agreement_one(
    tower: Tower, samples: int, seed: int, grid: tuple[int, int], margin: float = 0.1
) -> dict[str, Any]:
    """Each variant's decision against fixed-N at 4 × N, on one tower (one process).

    ``truth``: the plain fixed-N estimator at 4N. ``stopping_n`` and ``stopping_4n``:
    the adaptive run (capped at N, and at 4N) against every candidate taking all its
    batches (fixed-N on the same draws), so that every disagreement there is a
    stopping error.
    """
    from cobra_ppm.evaluation.runner import reasoner

    r = reasoner()
    options: dict[str, Any] = {"seed": seed, "grid": grid}
    truth = r.next_best_action(tower, samples=4 * samples, **options)
    plan = adaptive_plan(4 * samples)
    wide = r.action_query(tower, samples=4 * samples, **options)
    narrow = r.action_query(tower, samples=samples, adaptive=True, **options)
    adaptive = r.run_next_best_action(narrow)
    every_batch = dataclasses.replace(adaptive_plan(samples), stop=False)
    answers = {
        "fixed": (r.next_best_action(tower, samples=samples, **options), truth),
        "adaptive": (adaptive, truth),
        f"adaptive_margin_{margin:g}": (
            r.next_best_action(
                tower, samples=samples, plan=adaptive_plan(samples, margin=margin), **options
            ),
            truth,
        ),
        "budget": (
            r.next_best_action(
                tower, samples=samples, plan=budget_plan(samples, grid[0] * grid[1]), **options
            ),
            truth,
        ),
        "stopping_n": (adaptive, r.run_next_best_action(narrow, plan=every_batch)),
        "stopping_4n": (
            r.run_next_best_action(wide, plan=plan),
            r.run_next_best_action(wide, plan=dataclasses.replace(plan, stop=False)),
        ),
    }
    return {
        kind: {
            "same_set": answer.stable_set == reference.stable_set,
            "cells_agreeing": _cells_agreeing(answer, reference),
            "same_feasible": answer.feasible == reference.feasible,
            "action_mm": _distance_mm(answer, reference),
            "candidate_samples": sum(c.samples or 0 for c in answer.candidates),
            "rollouts": answer.routes.early_stop + answer.routes.full,
        }
        for kind, (answer, reference) in answers.items()
    }


def agreement_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"towers": len(rows)}
    for kind in rows[0] if rows else ():
        part = [r[kind] for r in rows]
        distances = [p["action_mm"] for p in part]
        out[kind] = {
            "same_stable_set": float(np.mean([p["same_set"] for p in part])),
            "cells_agreeing": float(np.mean([p["cells_agreeing"] for p in part])),
            "same_feasibility": float(np.mean([p["same_feasible"] for p in part])),
            "action_within_3mm": float(np.mean(np.asarray(distances) <= 3.0)),
            "action_mm_p50": percentile(distances, 50),
            "candidate_samples_per_query": float(np.mean([p["candidate_samples"] for p in part])),
            "rollouts_per_query": float(np.mean([p["rollouts"] for p in part])),
        }
    return out


def task2_budget(
    out: Path, *, towers: int, trials: int, samples: int, workers: int, progress: bool = True
) -> dict[str, Any]:
    """Task 2 with the budget variant, the oracle policy on the same executions too."""
    from cobra_ppm.evaluation.action_oracle import ActionOracleSettings, run_action_oracle
    from cobra_ppm.evaluation.action_task import (
        ActionSettings,
        execute,
        placement_draws,
        run_action,
    )
    from cobra_ppm.evaluation.towers import column

    settings = ActionSettings(
        towers=towers, trials=trials, samples=samples, budget=True, placement_noises=("isotropic",)
    )
    run = run_action(settings, out / "task2", workers=workers, progress=progress)
    oracle = run_action_oracle(
        out / "task2" / "action.json",
        ActionOracleSettings(trials=trials),
        out / "task2_oracle",
        workers=workers,
        progress=progress,
    )
    # the oracle's choice executed with the very draws the other policies got
    by_index = {r["index"]: r for r in oracle["towers"]}
    oracle_outcomes = []
    for record in run["towers"]:
        positions = np.array(record["true_positions"])
        tower = column(np.vstack([positions[:1, :2], np.diff(positions[:, :2], axis=0)]))
        xy = by_index[record["index"]]["best_xy"]
        noise = placement_draws(settings, record["index"], "isotropic")
        oracle_outcomes += execute(tower, np.array([*xy, 0.0]) + noise).tolist()
    table = run["table"]["isotropic"]
    rate = float(np.mean(oracle_outcomes))
    table["oracle"] = {
        "successes": int(np.sum(oracle_outcomes)),
        "failures": len(oracle_outcomes) - int(np.sum(oracle_outcomes)),
        "rate": rate,
    }
    records = run["towers"]
    return {
        "towers": towers,
        "trials": trials,
        "samples": samples,
        "isotropic": table,
        "none": run["table"]["none"],
        "oracle_own_draws_rate": oracle["rate"],
        "model_rollouts_per_query": float(np.mean([r["model_rollouts"] for r in records])),
        "budget_rollouts_per_query": float(np.mean([r["budget_rollouts"] for r in records])),
        "budget_candidate_samples_per_query": float(
            np.mean([sum(r["budget_samples"]) for r in records])
        ),
        "same_choice_mm_p50": percentile(
            [1e3 * math.dist(r["action"], r["budget_action"]) for r in records], 50
        ),
    }


def render(report: dict[str, Any]) -> list[str]:
    lines: list[str] = []
    rest = report.get("rest")
    if rest:
        lines.append("  next-best action over REST, same towers, interleaved (p50 / p95 ms):")
        for name, r in rest.items():
            if name.startswith("p50_ratio_"):
                lines.append(f"    {name[len('p50_ratio_') :].replace('_to_', ' / ')} p50: {r:.2f}")
                continue
            lines.append(
                f"    {name:<16} {r['p50_ms']:8.1f} / {r['p95_ms']:8.1f}   rollouts/query "
                f"{r['rollouts_per_query']:7.1f}   candidate-samples/query "
                f"{r['candidate_samples_per_query']:7.1f}   (n={r['n']})"
            )
    agreement = report.get("agreement")
    if agreement:
        lines.append(
            f"  decision agreement with fixed-N at 4N, {agreement['towers']} towers "
            f"(confidence {report.get('confidence', 0.95)}; stopping_n, stopping_4n: adaptive "
            "capped at N, 4N vs fixed-N at N, 4N on the same draws):"
        )
        for kind, a in agreement.items():
            if kind == "towers":
                continue
            lines.append(
                f"    {kind:<18} same stable set {100 * a['same_stable_set']:5.1f} %   "
                f"cells agreeing {100 * a['cells_agreeing']:5.1f} %   "
                f"action within 3 mm {100 * a['action_within_3mm']:5.1f} %   "
                f"candidate-samples/query {a['candidate_samples_per_query']:7.1f}   "
                f"rollouts/query {a['rollouts_per_query']:7.1f}"
            )
    quality = report.get("quality")
    if quality:
        from cobra_ppm.bench.adaptive_quality import render as render_quality

        lines += render_quality(quality)
    task2 = report.get("task2")
    if task2:
        iso = task2["isotropic"]
        lines.append(
            f"  Task 2, {task2['towers']} towers x {task2['trials']} executions (isotropic "
            "placement noise, same draws for every policy):"
        )
        for policy in ("baseline", "model", "budget", "oracle"):
            row = iso[policy]
            lines.append(
                f"    {policy:<9} {row['successes']:4d} / {row['successes'] + row['failures']:<4d}"
                f" {100 * row['rate']:5.1f} %"
            )
        none = task2["none"]
        lines.append(
            "    no placement noise: "
            + ", ".join(
                f"{p} {none[p]['successes']}/{none[p]['successes'] + none[p]['failures']}"
                for p in ("baseline", "model", "budget")
            )
        )
        lines.append(
            f"    rollouts/query: fixed-N {task2['model_rollouts_per_query']:.0f}, budget "
            f"{task2['budget_rollouts_per_query']:.0f}"
        )
    return lines
