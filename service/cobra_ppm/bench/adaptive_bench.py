"""The adaptive part of ``cobra-ppm bench``: fixed-N vs adaptive on the same towers.

- REST latency of next-best action, fixed-N and adaptive requests interleaved on
  one server (so both see the same machine load), with the rollouts each request
  cost (the server's ``cobra_rollouts_total`` counter before and after it) and the
  candidate-samples it spent;
- decision agreement through the Python API: fixed-N, adaptive and the budget
  variant against the fixed-N answer at 4 × N (the truth), per tower: the same
  stable set, and the chosen action within 3 mm;
- Task 2 (MuJoCo ground truth) with the budget variant beside the fixed-N model,
  the centre baseline and the policy that knows the true tower, on the same towers
  and the same placement-noise draws.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from cobra_ppm.bench.service_bench import Server
from cobra_ppm.bench.workload import percentile
from cobra_ppm.core.adaptive import budget_plan
from cobra_ppm.core.types import Tower

_ROLLOUTS = re.compile(r'^cobra_rollouts_total\{method="next_best_action"\} (\S+)$', re.M)


def _rollouts_so_far(client: httpx.Client) -> float:
    found = _ROLLOUTS.search(client.get("/metrics").text)
    return float(found.group(1)) if found else 0.0


def rest_side_by_side(
    server: Server, towers: list[Tower], samples: int, first_seed: int = 900
) -> dict[str, Any]:
    """Fixed-N and adaptive next-best action over REST, interleaved, same towers and seeds."""
    import time

    rows: dict[str, dict[str, list[float]]] = {
        kind: {"ms": [], "rollouts": [], "candidate_samples": []} for kind in ("fixed", "adaptive")
    }
    with httpx.Client(base_url=server.http_url, timeout=300) as client:
        for i, tower in enumerate(towers):
            body = {"tower": tower.to_dict(), "samples": samples, "seed": first_seed + i}
            order = ("fixed", "adaptive") if i % 2 == 0 else ("adaptive", "fixed")
            for kind in order:
                before = _rollouts_so_far(client)
                started = time.perf_counter()
                response = client.post(
                    "/v1/next-best-action", json={**body, "adaptive": kind == "adaptive"}
                )
                elapsed = (time.perf_counter() - started) * 1e3
                response.raise_for_status()
                answer = response.json()
                rows[kind]["ms"].append(elapsed)
                rows[kind]["rollouts"].append(_rollouts_so_far(client) - before)
                rows[kind]["candidate_samples"].append(
                    sum(c["samples"] for c in answer["candidates"])
                )
    out: dict[str, Any] = {}
    for kind, row in rows.items():
        out[kind] = {
            "n": len(row["ms"]),
            "p50_ms": percentile(row["ms"], 50),
            "p95_ms": percentile(row["ms"], 95),
            "rollouts_per_query": float(np.mean(row["rollouts"])),
            "candidate_samples_per_query": float(np.mean(row["candidate_samples"])),
        }
    out["p50_ratio_adaptive_to_fixed"] = out["adaptive"]["p50_ms"] / out["fixed"]["p50_ms"]
    return out


def _distance_mm(a: Any, b: Any) -> float:
    return 1e3 * math.hypot(a.action.x - b.action.x, a.action.y - b.action.y)


def agreement_one(tower: Tower, samples: int, seed: int, grid: tuple[int, int]) -> dict[str, Any]:
    """Fixed-N, adaptive and budget against fixed-N at 4 × N on one tower (one process)."""
    from cobra_ppm.evaluation.pool import reasoner

    r = reasoner()
    options: dict[str, Any] = {"seed": seed, "grid": grid}
    truth = r.next_best_action(tower, samples=4 * samples, **options)
    answers = {
        "fixed": r.next_best_action(tower, samples=samples, **options),
        "adaptive": r.next_best_action(tower, samples=samples, adaptive=True, **options),
        "budget": r.next_best_action(
            tower, samples=samples, plan=budget_plan(samples, grid[0] * grid[1]), **options
        ),
    }
    return {
        kind: {
            "same_set": answer.stable_set == truth.stable_set,
            "same_feasible": answer.feasible == truth.feasible,
            "action_mm": _distance_mm(answer, truth),
            "candidate_samples": sum(c.samples or 0 for c in answer.candidates),
            "rollouts": answer.rollouts,
        }
        for kind, answer in answers.items()
    }


def agreement_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"towers": len(rows)}
    for kind in ("fixed", "adaptive", "budget"):
        part = [r[kind] for r in rows]
        distances = [p["action_mm"] for p in part]
        out[kind] = {
            "same_stable_set": float(np.mean([p["same_set"] for p in part])),
            "same_feasibility": float(np.mean([p["same_feasible"] for p in part])),
            "action_within_3mm": float(np.mean(np.asarray(distances) <= 3.0)),
            "action_mm_p95": percentile(distances, 95),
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
        for kind in ("fixed", "adaptive"):
            r = rest[kind]
            lines.append(
                f"    {kind:<9} {r['p50_ms']:8.1f} / {r['p95_ms']:8.1f}   rollouts/query "
                f"{r['rollouts_per_query']:7.1f}   candidate-samples/query "
                f"{r['candidate_samples_per_query']:7.1f}   (n={r['n']})"
            )
        lines.append(f"    adaptive / fixed p50: {rest['p50_ratio_adaptive_to_fixed']:.2f}")
    agreement = report.get("agreement")
    if agreement:
        lines.append(
            f"  decision agreement with fixed-N at 4N, {agreement['towers']} towers "
            f"(confidence {report.get('confidence', 0.95)}):"
        )
        for kind in ("fixed", "adaptive", "budget"):
            a = agreement[kind]
            lines.append(
                f"    {kind:<9} same stable set {100 * a['same_stable_set']:5.1f} %   "
                f"action within 3 mm {100 * a['action_within_3mm']:5.1f} %   "
                f"candidate-samples/query {a['candidate_samples_per_query']:7.1f}   "
                f"rollouts/query {a['rollouts_per_query']:7.1f}"
            )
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
