"""Decision quality of adaptive next-best action: the success of the placement it picks.

Two independent 50-sample estimators rarely pick the same centroid, so agreement
with fixed-N says little; what a robot gets is the success of the placement. Per
tower (Task 2's precarious 2-cube towers, perceived through Table I noise):

- every policy chooses: fixed-N, adaptive, the budget variant, the centre of the
  perceived top (the baseline), and the policy that knows the true tower (the
  Task 2 oracle: the best cell of a 7 x 7 grid measured in MuJoCo on the true tower);
- each choice is executed ``trials`` times on the true tower in MuJoCo with the
  **same** placement-noise draws for every policy (σ_A 1.57 cm);
- the regret of each choice against a 4N fixed-N reference map: Φ_4N of the
  reference's own action minus Φ_4N of the policy's (the same 4N draws).

The difference of two policies' true success is paired tower by tower; its
interval is a bootstrap over towers (the towers are the independent units; the
executions of a tower share their draws across policies).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cobra_ppm.core.adaptive import budget_plan
from cobra_ppm.core.procedure import query_plan
from cobra_ppm.core.queries import ActionQuery, action_query
from cobra_ppm.core.results import NextBestActionResult
from cobra_ppm.evaluation.action_task import (
    ActionSettings,
    execute,
    placement_draws,
    query_body,
    tower_and_view,
)
from cobra_ppm.evaluation.runner import reasoner, run_records

# the model policies: how each answers a query (the Python API, one process)
MODEL_POLICIES: dict[str, Callable[[Any, ActionQuery], NextBestActionResult]] = {
    "fixed": lambda r, q: r.run_next_best_action(q),
    "adaptive": lambda r, q: r.run_next_best_action(q, plan=query_plan(q)),
    "budget": lambda r, q: r.run_next_best_action(
        q, plan=budget_plan(q.samples, q.grid[0] * q.grid[1])
    ),
}
POLICIES = (*MODEL_POLICIES, "baseline", "truth")
REFERENCE_FACTOR = 4  # the reference map's samples, in units of N


@dataclass(frozen=True)
class QualitySettings:
    towers: int = 48
    trials: int = 20
    samples: int = 50
    # Task 2's towers and noises with their own seed, so the bench is not Task 2's run
    seed: int = 21
    truth: bool = True  # also the policy that knows the true tower (~5 s a tower)
    reference: bool = True  # the 4N fixed-N map the regret is measured against
    models: tuple[str, ...] = tuple(MODEL_POLICIES)  # fixed first: the yardstick

    def action_settings(self) -> ActionSettings:
        return ActionSettings(
            towers=self.towers,
            trials=self.trials,
            samples=self.samples,
            seed=self.seed,
            placement_noises=("isotropic",),
        )


def tower_query(index: int, settings: QualitySettings) -> tuple[Any, Any, ActionQuery]:
    """The true tower, the perceived one, and the model's query on it."""
    task = settings.action_settings()
    tower, seen = tower_and_view(index, task)
    query = action_query(query_body(seen, task, index))  # Task 2's own query
    return tower, seen, query


def _truth_xy(index: int, tower: Any, trials: int) -> tuple[float, float]:
    from cobra_ppm.evaluation.action_oracle import ActionOracleSettings, oracle_case

    positions = [list(b.position) for b in tower.blocks]
    record = oracle_case((index, positions, ActionOracleSettings(trials=trials)))
    return float(record["best_xy"][0]), float(record["best_xy"][1])


def quality_case(job: tuple[int, QualitySettings]) -> dict[str, Any]:
    """One tower: every policy's choice, its executions, its regret on the 4N map."""
    index, settings = job
    r = reasoner()
    tower, seen, query = tower_query(index, settings)
    choices: dict[str, tuple[float, float]] = {}
    detail: dict[str, dict[str, Any]] = {}
    for name in settings.models:
        policy = MODEL_POLICIES[name]
        started = time.perf_counter()
        answer = policy(r, query)
        elapsed = (time.perf_counter() - started) * 1e3
        choices[name] = (answer.action.x, answer.action.y)
        detail[name] = {
            "feasible": answer.feasible,
            "chosen_by": answer.chosen_by,
            "stable_set": list(answer.stable_set),
            "p_action": answer.action.p_stable,
            "candidate_samples": int(sum(c.samples or 0 for c in answer.candidates)),
            "rollouts": answer.routes.early_stop + answer.routes.full,
            "ms": elapsed,
        }
    choices["baseline"] = (seen.top.position[0], seen.top.position[1])
    if settings.truth:
        choices["truth"] = _truth_xy(index, tower, trials=10)
    noise = placement_draws(settings.action_settings(), index, "isotropic")
    executions = {
        name: execute(tower, np.array([*xy, 0.0]) + noise).tolist() for name, xy in choices.items()
    }
    regret: dict[str, float] = {}
    if settings.reference:
        ref_query = dataclasses.replace(query, samples=REFERENCE_FACTOR * query.samples)
        ref = r.run_next_best_action(ref_query)
        names = list(choices)
        xy = np.array([choices[n] for n in names] + [(ref.action.x, ref.action.y)])
        p, _, _ = r.candidate_probabilities(ref_query, xy)
        regret = {n: float(p[-1] - p[i]) for i, n in enumerate(names)}
    return {
        "index": index,
        "choices": {n: list(xy) for n, xy in choices.items()},
        "success": {n: float(np.mean(o)) for n, o in executions.items()},
        "executions": executions,
        "regret": regret,
        "policies": detail,
    }


def paired_interval(
    a: np.ndarray, b: np.ndarray, *, level: float = 0.95, resamples: int = 10_000, seed: int = 0
) -> tuple[float, float, float]:
    """Mean of ``a - b`` (paired per tower) and its bootstrap interval over towers."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), size=(resamples, len(d)))].mean(axis=1)
    tail = 100 * (1 - level) / 2
    return (
        float(d.mean()),
        float(np.percentile(means, tail)),
        float(np.percentile(means, 100 - tail)),
    )


def summarise(records: list[dict[str, Any]], settings: QualitySettings) -> dict[str, Any]:
    names = [n for n in POLICIES if n in records[0]["success"]]
    success = {n: np.array([r["success"][n] for r in records]) for n in names}
    out: dict[str, Any] = {
        "towers": len(records),
        "trials": settings.trials,
        "samples": settings.samples,
        "seed": settings.seed,
        "success": {n: float(s.mean()) for n, s in success.items()},
        "vs_fixed": {},
    }
    for n in names:
        if n != "fixed":
            mean, lo, hi = paired_interval(success[n], success["fixed"])
            out["vs_fixed"][n] = {"difference": mean, "interval": [lo, hi]}
    if records[0]["regret"]:
        out["regret"] = {
            n: {
                "mean": float(np.mean([r["regret"][n] for r in records])),
                "p90": float(np.percentile([r["regret"][n] for r in records], 90)),
            }
            for n in names
        }
    out["models"] = {
        n: {
            "infeasible": int(sum(not r["policies"][n]["feasible"] for r in records)),
            "ms_p50": float(np.median([r["policies"][n]["ms"] for r in records])),
            "candidate_samples": float(
                np.mean([r["policies"][n]["candidate_samples"] for r in records])
            ),
            "rollouts": float(np.mean([r["policies"][n]["rollouts"] for r in records])),
        }
        for n in settings.models
    }
    fixed_ms = out["models"]["fixed"]["ms_p50"]
    for n in settings.models:
        out["models"][n]["ms_ratio_to_fixed"] = out["models"][n]["ms_p50"] / fixed_ms
    return out


def decision_quality(
    settings: QualitySettings, *, workers: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Run the towers over ``workers`` processes; the summary and every tower's record."""
    started = time.perf_counter()
    jobs = [(i, settings) for i in range(settings.towers)]
    records = run_records(
        quality_case, jobs, workers=workers, description="adaptive quality", progress=progress
    )
    summary = summarise(records, settings)
    summary["elapsed_s"] = time.perf_counter() - started
    return {"summary": summary, "towers": records}


def render(summary: dict[str, Any]) -> list[str]:
    lines = [
        f"  decision quality, {summary['towers']} towers x {summary['trials']} executions "
        f"(MuJoCo, the same placement draws for every policy; N = {summary['samples']}):"
    ]
    for n, rate in summary["success"].items():
        row = f"    {n:<9} true success {100 * rate:5.1f} %"
        if n in summary["vs_fixed"]:
            v = summary["vs_fixed"][n]
            lo, hi = v["interval"]
            row += (
                f"   vs fixed {100 * v['difference']:+5.1f} pts [{100 * lo:+.1f}, {100 * hi:+.1f}]"
            )
        if "regret" in summary:
            g = summary["regret"][n]
            row += f"   regret on the 4N map mean {g['mean']:.3f} p90 {g['p90']:.3f}"
        lines.append(row)
    for n, m in summary["models"].items():
        lines.append(
            f"    {n:<9} p50 {m['ms_p50']:7.1f} ms ({m['ms_ratio_to_fixed']:.2f}x fixed)  "
            f"candidate-samples {m['candidate_samples']:6.0f}  rollouts {m['rollouts']:6.0f}  "
            f"infeasible {m['infeasible']}"
        )
    return lines
