"""Calibrate the static-equilibrium screen against the full-horizon reference.

Draws noisy start states like the two queries do (3-block towers seen through the
paper's observation noise; placements of a third cube on random 2-block towers at
random grid cells with the paper's actuation noise), computes each state's static
margin, simulates every one with the reference (full 2 s horizon), and prints, for
candidate thresholds, the share of states the screen would still send to PyBullet
and how many it would decide differently from the reference.

    python benchmarks/calibrate_screen.py --states 1500   # ~2 x 40 s of PyBullet

The defaults in ``cobra_ppm.core.screen.ScreenThresholds`` come from this table.
"""

from __future__ import annotations

import argparse

import numpy as np

from cobra_ppm.core.geometry import candidate_grid, placement_batch, stability_batch
from cobra_ppm.core.physics import RolloutBatch
from cobra_ppm.core.pybullet_engine import PyBulletSimulator
from cobra_ppm.core.screen import static_margins
from cobra_ppm.core.types import Block, PhysicsConfig, PlacedBlock, Tower

SIGMA_Z, SIGMA_A, CUBE = 0.00469, 0.0157, 0.075


def _stack(parts: list[RolloutBatch]) -> RolloutBatch:
    return RolloutBatch(
        parts[0].sizes,
        parts[0].masses,
        parts[0].frictions,
        np.concatenate([b.positions for b in parts]),
        np.concatenate([b.orientations for b in parts]),
        np.concatenate([b.rest_positions for b in parts]),
    )


def stability_states(count: int, rng: np.random.Generator) -> RolloutBatch:
    parts = []
    for _ in range(count // 10):
        offsets = rng.normal(0, 0.02, (3, 2))
        offsets[0] = 0
        xy = np.cumsum(offsets, 0)
        tower = Tower(tuple(Block((xy[k, 0], xy[k, 1], CUBE / 2 + CUBE * k)) for k in range(3)))
        true = np.array([b.position for b in tower.blocks])[None].repeat(10, 0)
        parts.append(stability_batch(true + rng.normal(0, SIGMA_Z, (10, 3, 3)), tower))
    return _stack(parts)


def placement_states(count: int, rng: np.random.Generator, config: PhysicsConfig) -> RolloutBatch:
    parts = []
    for _ in range(count // 10):
        dx, dy = rng.normal(0, 0.015, 2)
        tower = Tower((Block((0, 0, CUBE / 2)), Block((dx, dy, 1.5 * CUBE))))
        target = candidate_grid(tower.top, (5, 5))[rng.integers(25)]
        true = np.array([b.position for b in tower.blocks])[None].repeat(10, 0)
        noise = rng.normal(0, SIGMA_A, (10, 3))
        placement = np.column_stack([target[0] + noise[:, 0], target[1] + noise[:, 1], noise[:, 2]])
        parts.append(
            placement_batch(
                true + rng.normal(0, SIGMA_Z, (10, 2, 3)), tower, PlacedBlock(), placement, config
            )
        )
    return _stack(parts)


def report(name: str, margins: np.ndarray, stable: np.ndarray, thresholds: list[float]) -> None:
    print(f"{name}: {len(margins)} states, {100 * stable.mean():.1f} % stand in the reference")
    outside_but_stood = int(np.sum((margins < 0) & stable))
    print(f"  centre of mass outside a support polygon yet standing: {outside_but_stood}")
    fell = margins[(~stable) & (margins > 0)]
    if fell.size:
        print(f"  fell although statically stable, up to {1e3 * fell.max():.2f} mm inside")
    for hi in thresholds:
        ambiguous = (margins >= 0) & (margins < hi)
        wrong = int(np.sum((margins >= hi) & ~stable) + np.sum((margins < 0) & stable))
        print(
            f"  stable margin {1e3 * hi:5.1f} mm: simulated {100 * ambiguous.mean():5.1f} %, "
            f"decided differently {wrong} ({100 * wrong / len(margins):.2f} %)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=1500)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    config = PhysicsConfig()
    with PyBulletSimulator(config) as reference:
        towers = stability_states(args.states, rng)
        report(
            "tower at rest",
            static_margins(towers),
            reference.rollout(towers).stable,
            [0.0015, 0.002, 0.0025, 0.003],
        )
        drops = placement_states(args.states, rng, config)
        report(
            "dropped block",
            static_margins(drops),
            reference.rollout(drops).stable,
            [0.004, 0.005, 0.006, 0.008, 0.012],
        )


if __name__ == "__main__":
    main()
