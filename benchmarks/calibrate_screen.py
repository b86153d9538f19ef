"""Calibrate the static-equilibrium screen against the full-horizon reference.

Draws noisy start states like the two queries do (3-block towers seen through the
paper's observation noise; placements of a third cube on random 2-block towers at
random grid cells with the paper's actuation noise), computes each state's static
margin, simulates every one with the reference (full 2 s horizon), and prints, for
candidate thresholds, the share of states the screen would still send to PyBullet
and how many it would decide differently from the reference.

    python benchmarks/calibrate_screen.py --states 1500   # ~2 x 40 s of PyBullet
    python benchmarks/calibrate_screen.py --states 3000 --edges 0.01 0.5   # random sizes

The defaults in ``cobra_ppm.core.screen.ScreenThresholds`` come from this table (the
paper's 7.5 cm cubes). With ``--edges LO HI`` every group of 10 states gets its own
cube edge, log-uniform in [LO, HI], with the paper's tower offsets, masses (∝ edge³)
and noise scaled to it; margins are then reported in paper-equivalent millimetres
(margin × 7.5 cm / edge, the units of the scaled thresholds, ``envelope.Scale``), per
band of edges, so one table says whether a threshold carries over in proportion.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from cobra_ppm.core.geometry import candidate_grid, placement_batch, stability_batch
from cobra_ppm.core.physics import RolloutBatch
from cobra_ppm.core.pybullet_engine import PyBulletSimulator
from cobra_ppm.core.support import static_margins
from cobra_ppm.core.types import Block, PhysicsConfig, PlacedBlock, Tower

SIGMA_Z, SIGMA_A, CUBE = 0.00469, 0.0157, 0.075
# bands of edges (m) the random-size tables are reported in
BANDS = (0.01, 0.02, 0.04, 0.06, 0.1, 0.2, 0.35, 0.5)


def _edge(rng: np.random.Generator, edges: tuple[float, float] | None) -> float:
    if edges is None:
        return CUBE
    return float(np.exp(rng.uniform(np.log(edges[0]), np.log(edges[1]))))


def _cube(xyz: tuple[float, float, float], edge: float) -> Block:
    return Block(xyz, size=(edge,) * 3, mass=0.1 * (edge / CUBE) ** 3)


def stability_states(
    count: int, rng: np.random.Generator, edges: tuple[float, float] | None = None
) -> list[RolloutBatch]:
    parts = []
    for _ in range(count // 10):
        edge = _edge(rng, edges)
        k = edge / CUBE
        offsets = rng.normal(0, 0.02 * k, (3, 2))
        offsets[0] = 0
        xy = np.cumsum(offsets, 0)
        tower = Tower(
            tuple(_cube((xy[j, 0], xy[j, 1], edge / 2 + edge * j), edge) for j in range(3))
        )
        true = np.array([b.position for b in tower.blocks])[None].repeat(10, 0)
        parts.append(stability_batch(true + rng.normal(0, SIGMA_Z * k, (10, 3, 3)), tower))
    return parts


def placement_states(
    count: int,
    rng: np.random.Generator,
    config: PhysicsConfig,
    edges: tuple[float, float] | None = None,
) -> list[RolloutBatch]:
    parts = []
    for _ in range(count // 10):
        edge = _edge(rng, edges)
        k = edge / CUBE
        dx, dy = rng.normal(0, 0.015 * k, 2)
        tower = Tower((_cube((0, 0, edge / 2), edge), _cube((dx, dy, 1.5 * edge), edge)))
        target = candidate_grid(tower.top, (5, 5))[rng.integers(25)]
        true = np.array([b.position for b in tower.blocks])[None].repeat(10, 0)
        noise = rng.normal(0, SIGMA_A * k, (10, 3))
        placement = np.column_stack([target[0] + noise[:, 0], target[1] + noise[:, 1], noise[:, 2]])
        placed = PlacedBlock(size=(edge,) * 3, mass=0.1 * k**3)
        parts.append(
            placement_batch(
                true + rng.normal(0, SIGMA_Z * k, (10, 2, 3)), tower, placed, placement, config
            )
        )
    return parts


def measure(
    reference: PyBulletSimulator, parts: list[RolloutBatch]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each state's margin in paper-equivalent metres, its reference verdict and edge."""
    margins, stable, edges = [], [], []
    for batch in parts:
        edge = float(np.min(batch.sizes))
        margins.append(static_margins(batch) * CUBE / edge)
        stable.append(reference.rollout(batch).stable)
        edges.append(np.full(batch.count, edge))
    return np.concatenate(margins), np.concatenate(stable), np.concatenate(edges)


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


def report_bands(
    name: str, measured: tuple[np.ndarray, np.ndarray, np.ndarray], thresholds: list[float]
) -> None:
    margins, stable, edges = measured
    bands = [b for b in itertools.pairwise(BANDS) if np.any(edges >= b[0])]
    for lo, hi in bands:
        inside = (edges >= lo) & (edges < hi)
        if inside.any():
            label = f"{name}, edges {100 * lo:g}-{100 * hi:g} cm"
            report(label, margins[inside], stable[inside], thresholds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=1500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--edges", type=float, nargs=2, metavar=("LO", "HI"), help="random cube edges, m"
    )
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    config = PhysicsConfig()
    edges = tuple(args.edges) if args.edges else None
    show = report_bands if edges else (lambda name, m, t: report(name, m[0], m[1], t))
    with PyBulletSimulator(config) as reference:
        towers = measure(reference, stability_states(args.states, rng, edges))
        show("tower at rest", towers, [0.0015, 0.002, 0.0025, 0.003])
        drops = measure(reference, placement_states(args.states, rng, config, edges))
        show("dropped block", drops, [0.004, 0.005, 0.006, 0.008, 0.012])


if __name__ == "__main__":
    main()
