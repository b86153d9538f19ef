"""The evaluation's "real world" noise and the noise the model is told about (SPEC §4).

The world perturbs what the robot perceives and where it places with the
anisotropic standard deviations the paper measured in Gazebo (Table I). The model
is configured, as in the paper, with their per-error averages (isotropic), or, in
the second run, with the per-axis values themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from cobra_ppm.core.types import Noise, Tower, Vec3

ZERO: Vec3 = (0.0, 0.0, 0.0)
# Table I of the paper, metres
TABLE_I_OBSERVATION_SIGMA: Vec3 = (0.00906, 0.00216, 0.00284)
TABLE_I_ACTION_SIGMA: Vec3 = (0.0179, 0.0277, 0.00146)
ISOTROPIC_OBSERVATION_SIGMA = 0.00469
ISOTROPIC_ACTION_SIGMA = 0.0157

ModelNoiseName = Literal["isotropic", "anisotropic"]
PlacementNoiseName = Literal["isotropic", "anisotropic", "none"]


def model_noise(name: ModelNoiseName) -> Noise:
    """The noise the model reasons with: the paper's averages, or Table I per axis."""
    if name == "isotropic":
        return Noise.isotropic(ISOTROPIC_OBSERVATION_SIGMA, ISOTROPIC_ACTION_SIGMA)
    if name == "anisotropic":
        return Noise(TABLE_I_OBSERVATION_SIGMA, ZERO, TABLE_I_ACTION_SIGMA, ZERO)
    raise ValueError(f"unknown model noise {name!r}")


def placement_sigma(name: PlacementNoiseName) -> Vec3:
    """The world's placement noise W_A for an execution run."""
    if name == "isotropic":
        return (ISOTROPIC_ACTION_SIGMA,) * 3
    if name == "anisotropic":
        return TABLE_I_ACTION_SIGMA
    if name == "none":
        return ZERO
    raise ValueError(f"unknown placement noise {name!r}")


@dataclass(frozen=True)
class WorldNoise:
    """The real world's W_Z (perception) and W_A (placement), zero-mean, per axis."""

    observation_sigma: Vec3 = TABLE_I_OBSERVATION_SIGMA
    action_sigma: Vec3 = (ISOTROPIC_ACTION_SIGMA,) * 3

    def perceive(self, tower: Tower, rng: np.random.Generator) -> Tower:
        """What the robot sees: every block's centre shifted by an independent W_Z draw."""
        noise = rng.normal(0.0, self.observation_sigma, size=(len(tower), 3))
        return Tower(
            tuple(
                replace(block, position=tuple(np.add(block.position, w).tolist()))
                for block, w in zip(tower.blocks, noise, strict=True)
            )
        )

    def place(self, xy: tuple[float, float], trials: int, rng: np.random.Generator) -> np.ndarray:
        """Applied placements (trials, 3) = (x, y, dz): the commanded (x, y) plus W_A."""
        noise = rng.normal(0.0, 1.0, size=(trials, 3)) * np.asarray(self.action_sigma)
        return np.array([xy[0], xy[1], 0.0]) + noise


def simulated_pairs(
    kind: str, pairs: int, rng: np.random.Generator, sigma: Vec3 | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A paired recording (reference, observed) (n, 3) drawn with Table I noise.

    Reference positions are block centres spread over a 20 cm square of table, one
    to three cubes high; the observed ones add zero-mean Gaussian noise of ``sigma``
    (default: Table I's measurement or placement values).
    """
    if sigma is None:
        sigma = TABLE_I_OBSERVATION_SIGMA if kind == "measurement" else TABLE_I_ACTION_SIGMA
    reference = np.column_stack(
        [
            rng.uniform(-0.1, 0.1, pairs),
            rng.uniform(-0.1, 0.1, pairs),
            0.0375 + 0.075 * rng.integers(0, 3, pairs),
        ]
    )
    return reference, reference + rng.normal(0.0, 1.0, (pairs, 3)) * np.asarray(sigma)
