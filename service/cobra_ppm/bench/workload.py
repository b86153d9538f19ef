"""Benchmark workloads through the Python API: fixed towers, fidelity, cost scaling.

Everything here compares the fast path with the reference mode *on the same
samples* (same seed, so the same latent states and actuation noise) and measures
both in the same run, so ratios are side by side on the same machine load.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from cobra_ppm.core.physics import Routes
from cobra_ppm.core.queries import Defaults
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.split import merge_parts
from cobra_ppm.core.types import Block, Limits, Tower

CUBE = 0.075


def stability_towers(count: int, seed: int = 2024, blocks: int = 3) -> list[Tower]:
    """Random single-column cube towers: horizontal offsets N(0, 1.5 cm) per level."""
    rng = np.random.default_rng(seed)
    towers = []
    for _ in range(count):
        offsets = rng.normal(0.0, 0.015, (blocks, 2))
        offsets[0] = 0.0
        xy = np.cumsum(offsets, axis=0)
        towers.append(
            Tower(
                tuple(
                    Block((float(x), float(y), CUBE / 2 + CUBE * k)) for k, (x, y) in enumerate(xy)
                )
            )
        )
    return towers


def action_towers(count: int, seed: int = 4048) -> list[Tower]:
    """Random 2-block towers for next-best action: top offset N(0, 1.2 cm) per axis."""
    rng = np.random.default_rng(seed)
    towers = []
    for _ in range(count):
        dx, dy = rng.normal(0.0, 0.012, 2)
        towers.append(
            Tower((Block((0.0, 0.0, CUBE / 2)), Block((float(dx), float(dy), 1.5 * CUBE))))
        )
    return towers


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q)) if values else float("nan")


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, float]:
    """``fn(*args, **kwargs)`` and its wall time in ms."""
    started = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, (time.perf_counter() - started) * 1e3


@dataclass
class Fidelity:
    """Fast vs reference on the same samples."""

    samples_compared: int = 0
    samples_agreeing: int = 0
    abs_dp: list[float] | None = None
    action_distance_mm: list[float] | None = None
    towers: int = 0

    def as_dict(self) -> dict[str, Any]:
        dp = self.abs_dp or []
        dist = self.action_distance_mm or []
        return {
            "towers": self.towers,
            "samples_compared": self.samples_compared,
            "verdict_agreement": self.samples_agreeing / max(1, self.samples_compared),
            "mean_abs_dp": float(np.mean(dp)) if dp else None,
            "max_abs_dp": float(np.max(dp)) if dp else None,
            "action_within_3mm": (float(np.mean(np.asarray(dist) <= 3.0)) if dist else None),
            "max_action_distance_mm": float(np.max(dist)) if dist else None,
        }


def stability_fidelity_one(tower: Tower, samples: int, seed: int) -> dict[str, Any]:
    """Per-sample verdicts and p of both modes for one stability query (same draws)."""
    with Reasoner(mode="fast") as fast, Reasoner(mode="reference") as ref:
        f, tf = timed(
            lambda: fast.stability(tower, samples=samples, seed=seed, return_samples=True)
        )
        r, tr = timed(ref.stability, tower, samples=samples, seed=seed, return_samples=True)
    assert f.samples_detail is not None and r.samples_detail is not None
    agree = sum(
        a.stable == b.stable for a, b in zip(f.samples_detail, r.samples_detail, strict=True)
    )
    return {
        "n": samples,
        "agree": agree,
        "dp": abs(f.p_stable - r.p_stable),
        "fast_ms": tf,
        "ref_ms": tr,
    }


def action_fidelity_one(
    tower: Tower, samples: int, seed: int, grid: tuple[int, int]
) -> dict[str, Any]:
    """Per-sample verdicts of every candidate, Φ and the chosen action, both modes."""
    out: dict[str, Any] = {}
    for mode in ("fast", "reference"):
        with Reasoner(mode=mode) as reasoner:
            query = reasoner.action_query(tower, samples=samples, seed=seed, grid=grid)
            captured: list[torch.Tensor] = []

            def evaluate(
                q: Any,
                points: np.ndarray,
                r: Reasoner = reasoner,
                seen: list[torch.Tensor] = captured,
            ) -> tuple[np.ndarray, float, Routes]:
                part = r.candidate_part(q, points)
                seen.append(torch.as_tensor(part.stable))  # the first call: the grid
                return merge_parts([part])

            answer, ms = timed(reasoner.run_next_best_action, query, evaluate)
        out[mode] = {"outcome": captured[0], "answer": answer, "ms": ms}
    fo, ro = out["fast"]["outcome"], out["reference"]["outcome"]
    fa, ra = out["fast"]["answer"], out["reference"]["answer"]
    dp = [abs(a.p_stable - b.p_stable) for a, b in zip(fa.candidates, ra.candidates, strict=True)]
    dist = 1e3 * float(np.hypot(fa.action.x - ra.action.x, fa.action.y - ra.action.y))
    return {
        "n": int(fo.numel()),
        "agree": int(torch.sum(fo == ro)),
        "dp": dp,
        "action_mm": dist,
        "fast_ms": out["fast"]["ms"],
        "ref_ms": out["reference"]["ms"],
        "rollouts": int(fa.rollouts),
    }


def cost_scaling(seed: int = 7) -> dict[str, list[dict[str, float]]]:
    """Fast-path cost as the work grows: blocks 3→10, samples 50→500, grid 5×5→9×9."""
    defaults = Defaults(limits=Limits(max_blocks=12, max_samples=1000, max_grid=15))
    result: dict[str, list[dict[str, float]]] = {"blocks": [], "samples": [], "grid": []}
    with Reasoner(defaults=defaults) as reasoner:
        for blocks in (3, 4, 6, 8, 10):
            towers = stability_towers(5, seed=seed + blocks, blocks=blocks)
            times = [timed(reasoner.stability, t, samples=50, seed=seed)[1] for t in towers]
            result["blocks"].append({"x": blocks, "p50_ms": percentile(times, 50)})
        towers = stability_towers(5, seed=seed)
        for samples in (50, 100, 200, 500):
            times = [timed(reasoner.stability, t, samples=samples, seed=seed)[1] for t in towers]
            result["samples"].append({"x": samples, "p50_ms": percentile(times, 50)})
        nba = action_towers(3, seed=seed)
        for size in (5, 7, 9):
            times = [
                timed(reasoner.next_best_action, t, samples=50, seed=seed, grid=(size, size))[1]
                for t in nba
            ]
            result["grid"].append({"x": size * size, "p50_ms": percentile(times, 50)})
    return result


def plot_scaling(scaling: dict[str, list[dict[str, float]]], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {
        "blocks": "blocks per tower (stability, 50 samples)",
        "samples": "samples (stability, 3 blocks)",
        "grid": "candidates (next-best action, 50 samples)",
    }
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (key, rows) in zip(axes, scaling.items(), strict=True):
        ax.plot([r["x"] for r in rows], [r["p50_ms"] for r in rows], "o-")
        ax.set_xlabel(labels[key])
        ax.set_ylabel("p50 latency, ms (one process)")
        ax.grid(alpha=0.3)
    fig.suptitle("COBRA-PPM fast path: cost as the work grows")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
