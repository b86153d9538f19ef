"""Run evaluation cases over a spawn process pool, one Reasoner and MuJoCo per worker.

PyBullet clients are not fork-safe and torch threads fight for cores (SPEC §5), so
workers are started with ``spawn`` and each builds its own engines on first use.
Every case is seeded by its own index, and every rollout in both engines is a
pure function of its start state, so the figures do not depend on the number of
workers or on which worker ran which case. ``workers=1`` runs in-process (tests).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

from tqdm import tqdm

from cobra_ppm.core.types import PhysicsConfig

T = TypeVar("T")
R = TypeVar("R")

_engines: dict[str, Any] = {}


def reasoner() -> Any:
    """This process's Reasoner (fast mode, one PyBullet client), built on first use."""
    if "reasoner" not in _engines:
        from cobra_ppm.core.reasoner import Reasoner

        _engines["reasoner"] = Reasoner(physics=PhysicsConfig())
    return _engines["reasoner"]


def ground_truth() -> Any:
    """This process's MuJoCo ground-truth simulator, built on first use."""
    if "mujoco" not in _engines:
        from cobra_ppm.evaluation.mujoco_engine import MuJoCoSimulator

        _engines["mujoco"] = MuJoCoSimulator(PhysicsConfig())
    return _engines["mujoco"]


def model_simulator() -> Any:
    """A full-horizon PyBullet simulator in this process (for the sim gap)."""
    if "pybullet" not in _engines:
        from cobra_ppm.core.pybullet_engine import PyBulletSimulator

        _engines["pybullet"] = PyBulletSimulator(PhysicsConfig())  # full horizon: no options
    return _engines["pybullet"]


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def run_cases(
    case: Callable[[T], R],
    items: Iterable[T],
    *,
    workers: int,
    total: int | None = None,
    description: str = "cases",
    progress: bool = True,
) -> Iterator[R]:
    """``case(item)`` for every item, in any order, with a tqdm bar; results as they come."""
    bar = tqdm(total=total, desc=description, disable=not progress, unit="case")
    try:
        if workers <= 1:
            for item in items:
                yield case(item)
                bar.update()
            return
        context = multiprocessing.get_context("spawn")
        with context.Pool(workers, initializer=_init_worker) as pool:
            for result in pool.imap_unordered(case, items):
                yield result
                bar.update()
    finally:
        bar.close()


def run_records(
    case: Callable[[T], dict[str, Any]],
    jobs: list[T],
    *,
    workers: int,
    description: str,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Every job's record, in the order of their ``index`` whatever order they finished."""
    records = run_cases(
        case, jobs, workers=workers, total=len(jobs), description=description, progress=progress
    )
    return sorted(records, key=lambda r: r["index"])
