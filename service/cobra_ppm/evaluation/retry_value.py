"""What a retry's decision is worth, without the luck of its one placement draw.

A build run's first retry (:mod:`~cobra_ppm.evaluation.build_task`) faced a true tower
and fresh looks; its verdict is one draw of the placement noise W_A. Two retry
policies compared on those verdicts differ mostly by that luck: 93 first retries in a
200-trial run, a few discordant pairs. Here each arm's commanded action on the
recorded true tower is released ``draws`` times in MuJoCo, with placement draws common
to every arm of a situation. That gives P(stood | true tower, action), the verdict
averaged over W_A, so the paired differences between arms are much tighter than the
verdicts' differences.

The situations are the first retries of ``nba`` (``nba-cf`` sends the same bodies up
to them). The arms:

* ``nba``: the plain retry's action as recorded (its fresh looks only);
* ``nba-cf``: the counterfactual retry's action as recorded (the failure's
  ``posterior`` as ``prior``), when the run holds that policy;
* ``fused``: the next-best action on the failed attempt's looks and the retry's looks
  together, no counterfactual. The failure's posterior holds the first look, so this
  says what keeping that look alone is worth;
* ``cf@S`` for each S in ``cf_samples``: the counterfactual re-asked with S draws, its
  posterior carried as the retry's prior (the run's query seeds);
* ``extra`` arms: another run's nba-cf retries on the same situations (:func:`rescored`);
* ``cf+seen@S`` (with ``seen``): as ``cf@S``, and the robot saw where it let the cube go
  (SPEC §8 ``achieved``: the true release position through the world's perception
  noise, with the model's σ), evidence on W_A that the loop does not assume. Under the
  loop's isotropic model noise it is mostly evidence the model thought impossible, and
  the counterfactual draws up to its maximum to say so (seconds per situation).

Steps recorded before ``true_tower`` and ``looks`` existed cannot be re-examined, and
the study says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from cobra_ppm.core.geometry import placement_batch
from cobra_ppm.core.types import Block, PhysicsConfig, PlacedBlock, Tower
from cobra_ppm.evaluation.build_task import (
    _COUNTERFACTUAL_SEEDS,
    PLACED_FELL,
    STOOD,
    Answers,
    BuildSettings,
    Release,
    _counterfactual_prior,
    _query_seed,
    decide,
    query_body,
    release,
)
from cobra_ppm.evaluation.noise import model_noise, placement_sigma
from cobra_ppm.evaluation.runner import run_cases

# the seen release's perception draws: a stream of its own (the loop's are 1 and 2)
_SEEN_STREAM = 7


@dataclass(frozen=True)
class Situation:
    """One first retry of ``nba``: the failed step, the retry and nba-cf's retry."""

    trial: int
    decision: int  # the failed step's index among the trial's decisions
    failed: dict[str, Any]
    retry: dict[str, Any]
    cf_retry: dict[str, Any] | None
    cf_failed: dict[str, Any] | None = None  # nba-cf's record of the failure's counterfactual


def settings_of(report: dict[str, Any]) -> BuildSettings:
    """The run's :class:`BuildSettings` from its ``build.json``."""
    known = {f.name for f in fields(BuildSettings)}
    raw = {k: v for k, v in report["settings"].items() if k in known}
    for key in ("grid", "world_observation_sigma", "policies"):
        raw[key] = tuple(raw[key])
    raw["start"] = tuple(tuple(p) for p in raw["start"])
    return BuildSettings(**raw)


def first_retry_index(steps: list[dict[str, Any]]) -> int | None:
    """The index of a trial's first retry step, or None if it never retried."""
    return next((i for i, s in enumerate(steps) if s["attempt"] > 0), None)


def situations(report: dict[str, Any]) -> list[Situation]:
    """Every trial's first retry under ``nba``, with nba-cf's retry of the same trial."""
    by = {
        p: {t["trial"]: t for t in report["trials"] if t["policy"] == p} for p in ("nba", "nba-cf")
    }
    out = []
    for trial, record in sorted(by["nba"].items()):
        steps = record["steps"]
        k = first_retry_index(steps)
        if k is None:
            continue
        if "true_tower" not in steps[k] or "looks" not in steps[k - 1]:
            raise ValueError(
                f"trial {trial}: its steps carry no true_tower/looks (a run from before "
                "they were recorded); run eval build again"
            )
        other = by["nba-cf"].get(trial)
        cf_retry = other["steps"][k] if other is not None and len(other["steps"]) > k else None
        if other is not None and (cf_retry is None or cf_retry["attempt"] != steps[k]["attempt"]):
            raise ValueError(
                f"trial {trial}: nba-cf's step {k} is not its first retry, though nba and "
                "nba-cf send the same bodies until one (a run edited or mixed from two runs?)"
            )
        cf_failed = other["steps"][k - 1].get("counterfactual") if other is not None else None
        out.append(Situation(trial, k - 1, steps[k - 1], steps[k], cf_retry, cf_failed))
    return out


def tower_of(rows: list[list[float]]) -> Tower:
    """A recorded true tower: [x, y, z, qx, qy, qz, qw] per block, bottom first."""
    return Tower(
        tuple(
            Block(position=(r[0], r[1], r[2]), orientation=(r[3], r[4], r[5], r[6]), id=f"b{i}")
            for i, r in enumerate(rows)
        )
    )


def looks_of(step: dict[str, Any]) -> list[Tower]:
    """A step's perceived towers (axis-aligned cubes, as the loop perceives them)."""
    return [
        Tower(tuple(Block(position=(p[0], p[1], p[2]), id=f"b{i}") for i, p in enumerate(look)))
        for look in step["looks"]
    ]


def seen_release(
    truth: Tower, applied: list[float], settings: BuildSettings, trial: int
) -> dict[str, Any]:
    """Where the robot saw the cube it let go: the ``achieved`` field of a counterfactual."""
    positions = np.array([b.position for b in truth.blocks], dtype=float)[None]
    batch = placement_batch(
        positions, truth, PlacedBlock(), np.asarray(applied, dtype=float)[None], PhysicsConfig()
    )
    rng = np.random.default_rng([settings.seed, trial, _SEEN_STREAM])
    seen = batch.positions[0, -1] + rng.normal(0.0, settings.world_observation_sigma)
    sigma = model_noise(settings.model_noise).observation_sigma
    return {"position": [float(v) for v in seen], "sigma": [float(v) for v in sigma]}


def expected_stood(truth: Tower, action: list[float], sigma: np.ndarray, w: np.ndarray) -> float:
    """P(stood) of ``action`` on ``truth`` over the placement draws ``w`` (K, 3), in MuJoCo."""
    aim = np.array([action[0], action[1], 0.0])
    return float(np.mean([release(truth, aim + d * sigma).outcome == STOOD for d in w]))


def failure_query(
    situation: Situation, settings: BuildSettings
) -> tuple[dict[str, Any], int, Release]:
    """The failed decision's body, its counterfactual's seed and the release that failed.

    The seed is the one the run recorded (nba-cf's failed step), else the loop's rule:
    ``_build_trial`` asks the k-th decision's counterfactual with seed index
    ``_COUNTERFACTUAL_SEEDS + k + 1``.
    """
    failed = situation.failed
    truth = tower_of(failed["true_tower"])
    body = query_body("nba", looks_of(failed), truth, None, settings, failed["seed"])
    rule = _query_seed(settings, situation.trial, _COUNTERFACTUAL_SEEDS + situation.decision + 1)
    seed = int(situation.cf_failed.get("seed", rule)) if situation.cf_failed else rule
    fell = Release(PLACED_FELL, (len(truth),), tower_of(situation.retry["true_tower"]))
    return body, seed, fell


def rescored(report: dict[str, Any], other: dict[str, Any], name: str) -> dict[int, list[float]]:
    """``other`` run's nba-cf first-retry actions, per trial, to score as arm ``name``.

    Only where ``other``'s nba trial is ``report``'s step for step (action, applied
    placement, outcome): the same situation. An older run, recorded before
    ``true_tower``, can be scored this way on a newer run of the same seeds.
    """

    def steps(run: dict[str, Any], policy: str) -> dict[int, list[dict[str, Any]]]:
        return {t["trial"]: t["steps"] for t in run["trials"] if t["policy"] == policy}

    ours, theirs, cf = steps(report, "nba"), steps(other, "nba"), steps(other, "nba-cf")
    out = {}
    for trial, mine in ours.items():
        keys = [(s["action"], s["applied"], s["outcome"]) for s in mine]
        if trial not in cf or keys != [
            (s["action"], s["applied"], s["outcome"]) for s in theirs.get(trial, [])
        ]:
            continue
        k = first_retry_index(mine)
        if k is not None and len(cf[trial]) > k:
            out[trial] = cf[trial][k]["action"]
    if not out:
        raise ValueError(f"{name}: no trial of that run is this run's nba trial step for step")
    return out


def arms_of(
    job: tuple[Situation, BuildSettings, int, tuple[int, ...], bool, int, dict[str, Any]],
) -> dict[str, Any]:
    """Every arm's retry action in one situation and its expected P(stood)."""
    situation, settings, draws, cf_samples, with_seen, seed, extra = job
    failed, retry = situation.failed, situation.retry
    truth = tower_of(retry["true_tower"])
    answers = Answers(None)
    actions: dict[str, list[float]] = {"nba": retry["action"]}
    if situation.cf_retry is not None:
        actions["nba-cf"] = situation.cf_retry["action"]
    actions.update({name: by[situation.trial] for name, by in extra.items()})
    fused_looks = looks_of(failed) + looks_of(retry)
    _, fused = decide("nba", fused_looks, truth, None, settings, retry["seed"], answers)
    actions["fused"] = fused["action"]
    body, cf_seed, fell = failure_query(situation, settings)
    variants: list[tuple[str, dict[str, Any] | None]] = [("cf", None)]
    if with_seen:
        failed_truth = tower_of(failed["true_tower"])
        seen = seen_release(failed_truth, failed["applied"], settings, situation.trial)
        variants.append(("cf+seen", seen))
    for samples in cf_samples:
        for arm, achieved in variants:
            name = f"{arm}@{samples}"
            prior = _counterfactual_prior(
                body, dict(failed), fell, settings, answers, cf_seed, samples, achieved
            )
            _, step = decide("nba", looks_of(retry), truth, prior, settings, retry["seed"], answers)
            actions[name] = step["action"]
    w = np.random.default_rng([seed, situation.trial]).normal(size=(draws, 3))
    sigma = np.asarray(placement_sigma(settings.placement_noise))
    return {
        "trial": situation.trial,
        "level": retry["level"],
        "verdict": {"nba": retry["outcome"] == STOOD}
        | (
            {} if situation.cf_retry is None else {"nba-cf": situation.cf_retry["outcome"] == STOOD}
        ),
        "actions": actions,
        "expected_stood": {arm: expected_stood(truth, a, sigma, w) for arm, a in actions.items()},
    }


def paired_mean(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """Mean of a - b over situations, 95 % normal interval (the runs hold ~100 of them)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    n = int(d.size)
    half = 1.96 * float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else math.inf
    mean = float(d.mean()) if n else math.nan
    return {"difference": mean, "interval": [mean - half, mean + half], "n": n}


def study(
    report: dict[str, Any],
    *,
    draws: int = 100,
    cf_samples: tuple[int, ...] = (),
    seen: bool = False,
    extra: dict[str, dict[int, list[float]]] | None = None,
    seed: int = 0,
    workers: int = 1,
    progress: bool = False,
) -> dict[str, Any]:
    """Every situation's arms, their mean expected P(stood), each arm against ``nba``."""
    settings = settings_of(report)
    found = situations(report)
    extra = extra or {}
    # an extra arm (``rescored``) is compared on the situations it has an action for
    found = [s for s in found if all(s.trial in by for by in extra.values())]
    jobs = [(s, settings, draws, cf_samples, seen, seed, extra) for s in found]
    rows = sorted(
        run_cases(
            arms_of,
            jobs,
            workers=workers,
            total=len(jobs),
            description="retries",
            progress=progress,
        ),
        key=lambda r: r["trial"],
    )
    arms = list(rows[0]["expected_stood"]) if rows else []
    table = {arm: float(np.mean([r["expected_stood"][arm] for r in rows])) for arm in arms}
    paired = {
        f"{arm} - nba": paired_mean(
            np.array([r["expected_stood"][arm] for r in rows]),
            np.array([r["expected_stood"]["nba"] for r in rows]),
        )
        for arm in arms
        if arm != "nba"
    }
    return {
        "situations": len(rows),
        "draws": draws,
        "expected_stood": table,
        "paired": paired,
        "rows": rows,
    }
