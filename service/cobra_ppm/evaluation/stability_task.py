"""Task 1 (SPEC §4): stability prediction on random 3-block towers.

Each tower is labelled by MuJoCo on its true, noise-free state; the model sees it
through the world's anisotropic measurement noise (Table I) and answers
``Φ_stable`` with its own configured noise (isotropic averages by default).
Figures: accuracy, F1, precision and recall at the Youden threshold, ROC AUC,
Brier score, PR and reliability curves (:mod:`.metrics`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cobra_ppm.core.types import Vec3
from cobra_ppm.evaluation import metrics, plots
from cobra_ppm.evaluation.noise import (
    TABLE_I_OBSERVATION_SIGMA,
    ModelNoiseName,
    WorldNoise,
    model_noise,
)
from cobra_ppm.evaluation.pool import ground_truth, reasoner, run_records
from cobra_ppm.evaluation.results import case_seed, provenance, write_json
from cobra_ppm.evaluation.towers import STABILITY_OFFSET_SIGMA, random_tower, stands

PAPER = {
    "accuracy": 0.886,
    "f1": 0.909,
    "precision": 0.955,
    "recall": 0.868,
    "auc": 0.961,
    "threshold": 0.40,
}


@dataclass(frozen=True)
class StabilitySettings:
    towers: int = 1000
    samples: int = 50
    seed: int = 0
    model_noise: ModelNoiseName = "isotropic"
    world_observation_sigma: Vec3 = TABLE_I_OBSERVATION_SIGMA
    offset_sigma: float = STABILITY_OFFSET_SIGMA
    blocks: int = 3


def stability_case(job: tuple[int, StabilitySettings]) -> dict[str, Any]:
    """One tower: draw it, label it in MuJoCo, perceive it, ask the model."""
    index, settings = job
    rng = np.random.default_rng([settings.seed, index])
    tower = random_tower(rng, settings.blocks, settings.offset_sigma)
    label = stands(tower, ground_truth())
    seen = WorldNoise(observation_sigma=settings.world_observation_sigma).perceive(tower, rng)
    answer = reasoner().stability(
        seen,
        samples=settings.samples,
        seed=case_seed(settings.seed, index),
        noise=model_noise(settings.model_noise),
    )
    return {
        "index": index,
        "label": label,
        "p_stable": answer.p_stable,
        "ess": answer.ess,
        "true_positions": [list(b.position) for b in tower.blocks],
        "perceived_positions": [list(b.position) for b in seen.blocks],
    }


def run_stability(
    settings: StabilitySettings, out: Path, *, workers: int = 1, progress: bool = True
) -> dict[str, Any]:
    """Run Task 1, write ``stability.json`` and the ROC, PR and reliability PNGs."""
    started = time.perf_counter()
    jobs = [(i, settings) for i in range(settings.towers)]
    records = run_records(
        stability_case, jobs, workers=workers, description="stability", progress=progress
    )
    labels = np.array([r["label"] for r in records], dtype=bool)
    scores = np.array([r["p_stable"] for r in records])
    report: dict[str, Any] = {
        "task": "stability",
        "settings": asdict(settings),
        "metrics": metrics.stability_report(labels, scores),
        "paper": PAPER,
        "elapsed_s": time.perf_counter() - started,
        "provenance": provenance(),
        "workers": workers,
        "towers": records,
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "stability.json", report)
    title = f"Task 1, model noise {settings.model_noise}"
    plots.roc_png(report["metrics"], out / "roc.png", title)
    plots.pr_png(report["metrics"], out / "pr.png", title)
    plots.reliability_png(report["metrics"], out / "reliability.png", title)
    return report
