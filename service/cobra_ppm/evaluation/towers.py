"""Random towers of 7.5 cm cubes for the two tasks, and their ground-truth labels.

Each block's centre is offset horizontally from the one below by an independent
``N(0, s²)`` draw per axis (the bottom block at the origin, cubes axis-aligned,
seated exactly on each other). The one free parameter ``s`` of each task was set
once, for class balance only (docs/evaluation.md records the tuning runs):

- Task 1 (3 blocks): ``STABILITY_OFFSET_SIGMA`` makes about two thirds of the
  towers stand in MuJoCo (the paper's ~659 of 1000).
- Task 2 (2 blocks, redrawn until the pair stands in MuJoCo):
  ``ACTION_OFFSET_SIGMA`` makes the centre baseline succeed about 74 % of the time
  under full noise, as in the paper.
"""

from __future__ import annotations

import numpy as np

from cobra_ppm.core.geometry import stability_batch
from cobra_ppm.core.physics import Simulator
from cobra_ppm.core.types import Block, Tower

EDGE = 0.075
STABILITY_OFFSET_SIGMA = 0.0215
ACTION_OFFSET_SIGMA = 0.027
MAX_REDRAWS = 1000


def column(offsets_xy: np.ndarray) -> Tower:
    """A tower of cubes; ``offsets_xy`` (B, 2) is each block's shift from the one below."""
    xy = np.cumsum(np.asarray(offsets_xy, dtype=float), axis=0)
    z = EDGE / 2 + EDGE * np.arange(len(xy))
    return Tower(
        tuple(
            Block(position=(float(x), float(y), float(h)), id=f"b{i}")
            for i, ((x, y), h) in enumerate(zip(xy, z, strict=True))
        )
    )


def random_tower(rng: np.random.Generator, blocks: int, offset_sigma: float) -> Tower:
    """A tower of ``blocks`` cubes, the bottom one at the origin."""
    offsets = rng.normal(0.0, offset_sigma, size=(blocks, 2))
    offsets[0] = 0.0
    return column(offsets)


def stands(tower: Tower, simulator: Simulator) -> bool:
    """The ground-truth label: does the noise-free tower stand?"""
    positions = np.array([[b.position for b in tower.blocks]])
    return bool(simulator.rollout(stability_batch(positions, tower)).stable[0])


def standing_tower(
    rng: np.random.Generator, blocks: int, offset_sigma: float, simulator: Simulator
) -> Tower:
    """A random tower redrawn until it stands in ``simulator`` (Task 2's start states)."""
    for _ in range(MAX_REDRAWS):
        tower = random_tower(rng, blocks, offset_sigma)
        if stands(tower, simulator):
            return tower
    raise RuntimeError(f"no standing tower in {MAX_REDRAWS} draws at sigma {offset_sigma}")
