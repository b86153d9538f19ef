"""The calibration replays the stop rule the engine runs, scaled as the engine scales it.

``benchmarks/calibrate_stop.py`` records full-horizon traces and replays stop rules
offline; its tables are only evidence for the engine if the replay of the shipped
rule gives the engine's own verdicts and steps, state for state, at every block size.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from cobra_ppm.bench.envelope_fidelity import OPEN_ENVELOPE
from cobra_ppm.core.geometry import candidate_grid, placement_batch
from cobra_ppm.core.physics import EARLY_STOP, RolloutOptions
from cobra_ppm.core.pybullet_engine import PyBulletSimulator
from cobra_ppm.core.types import Block, PhysicsConfig, PlacedBlock, Tower

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "calibrate_stop.py"


def _calibration():
    spec = importlib.util.spec_from_file_location("calibrate_stop", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _placements(edge: float, count: int, seed: int):
    """Noisy releases of a cube of ``edge`` on the grid of a two-cube tower of that size."""
    rng = np.random.default_rng(seed)
    k = edge / 0.075
    cube = dict(size=(edge,) * 3, mass=0.1 * k**3)
    tower = Tower((Block((0, 0, edge / 2), **cube), Block((0.02 * k, 0, 1.5 * edge), **cube)))
    targets = candidate_grid(tower.top, (5, 5))[rng.integers(25, size=count)]
    noise = rng.normal(0, 0.0157 * k, (count, 3))
    placement = np.column_stack([targets + noise[:, :2], noise[:, 2]])
    true = np.array([b.position for b in tower.blocks])[None].repeat(count, 0)
    positions = true + rng.normal(0, 0.0047 * k, true.shape)
    return placement_batch(positions, tower, PlacedBlock(**cube), placement, PhysicsConfig())


@pytest.mark.parametrize("edge", [0.075, 0.2])
def test_the_replay_of_the_shipped_rule_gives_the_engines_verdicts_and_steps(edge):
    calibration = _calibration()
    batch = _placements(edge, 24, seed=int(edge * 1000))
    with calibration.Recorder() as recorder:
        recorder.rollout(batch)
        traces, final = np.stack(recorder.traces).astype(float), np.array(recorder.verdicts)
    drops = (batch.positions[..., 2] - batch.rest_positions[..., 2]).max(axis=1)
    edges = np.full(batch.count, edge)
    verdict, steps = calibration.replay(
        traces, drops, final=final, edges=edges, **calibration.CURRENT
    )
    with PyBulletSimulator() as engine:
        ran = engine.rollout(batch, RolloutOptions(envelope=OPEN_ENVELOPE))
    early = ran.routes == EARLY_STOP
    assert early.sum() >= batch.count // 2  # the rule decides most of them early
    assert verdict.tolist() == ran.stable.tolist()
    assert steps[early].tolist() == ran.steps[early].tolist()
