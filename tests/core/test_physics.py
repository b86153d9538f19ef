"""The real PyBullet transition: clear-cut towers and the IsStable verdict."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_ppm.core.envelope import DEFAULT_ENVELOPE
from cobra_ppm.core.geometry import stability_batch
from cobra_ppm.core.physics import EARLY_STOP, FULL, RolloutOptions
from cobra_ppm.core.pybullet_engine import PyBulletSimulator
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Tower

ALIGNED = Tower(tuple(Block((0.0, 0.0, 0.0375 + 0.075 * i)) for i in range(3)))
OVERHANG = Tower((Block((0.0, 0.0, 0.0375)), Block((0.0, 0.0, 0.1125)), Block((0.05, 0.0, 0.1875))))


@pytest.fixture(scope="module", params=["fast", "reference"])
def reasoner(request):
    with Reasoner(mode=request.param) as r:
        yield r


def test_aligned_cubes_are_stable(reasoner):
    result = reasoner.stability(ALIGNED, samples=20, seed=1)
    assert result.p_stable >= 0.95
    assert result.stable


def test_top_cube_overhanging_by_5cm_is_unstable(reasoner):
    result = reasoner.stability(OVERHANG, samples=20, seed=1)
    assert result.p_stable <= 0.05
    assert not result.stable


def test_rollout_is_a_pure_function_of_the_start_state():
    positions = np.array([[b.position for b in OVERHANG.blocks]] * 2)
    positions[1, 2, 0] = 0.036  # a borderline top block
    batch = stability_batch(positions, OVERHANG)
    with PyBulletSimulator() as sim:
        first = sim.rollout(batch.subset(np.array([1])))
        sim.rollout(batch.subset(np.array([0, 0])))  # unrelated history in between
        again = sim.rollout(batch.subset(np.array([1])))
    assert first.displacement[0] == again.displacement[0]  # bit for bit
    assert first.tilt_deg[0] == again.tilt_deg[0]


def test_early_stop_reports_fewer_steps_and_the_same_verdicts():
    rng = np.random.default_rng(3)
    base = np.array([b.position for b in ALIGNED.blocks])
    positions = base + rng.normal(0, 0.02, (30, 3, 3))
    batch = stability_batch(positions, ALIGNED)
    with PyBulletSimulator() as ref, PyBulletSimulator() as fast:
        r, f = ref.rollout(batch), fast.rollout(batch, RolloutOptions(DEFAULT_ENVELOPE))
    np.testing.assert_array_equal(r.stable, f.stable)
    assert 0 < r.stable.sum() < 30  # the set has both outcomes
    assert f.steps.mean() < 0.3 * r.steps.mean()
    assert (r.steps == 480).all()
    assert (r.routes == FULL).all() and np.mean(f.routes == EARLY_STOP) > 0.9


def test_the_kept_world_equals_a_fresh_world_bit_for_bit_across_rebuilds():
    """300 varied rollouts (1-5 blocks, sizes, masses, frictions, yaw, drops): the engine
    that keeps its table world (rebuilt every 29 rollouts here, so the run crosses ten
    rebuilds) gives exactly the end state of a world rebuilt for every rollout."""
    from cobra_ppm.core.physics import RolloutBatch
    from cobra_ppm.core.types import PhysicsConfig

    rng = np.random.default_rng(2026)
    config = PhysicsConfig(horizon=0.25)
    kept = PyBulletSimulator(config, rebuild_every=29)
    fresh = PyBulletSimulator(config, rebuild_every=1)
    compared = 0
    with kept, fresh:
        while compared < 300:
            n_blocks = int(rng.integers(1, 6))
            sizes = rng.uniform(0.02, 0.2, (n_blocks, 3))
            masses = rng.uniform(0.05, 5.0, n_blocks)
            frictions = rng.uniform(0.2, 1.0, n_blocks)
            m = 10
            z = np.cumsum(sizes[:, 2]) - sizes[:, 2] / 2
            positions = np.zeros((m, n_blocks, 3))
            positions[..., :2] = rng.normal(0, 0.01, (m, n_blocks, 2))
            positions[..., 2] = z
            rest = positions.copy()
            positions[:, -1, 2] += rng.uniform(0, 0.03, m)  # a released top block
            yaw = rng.uniform(-np.pi, np.pi, (m, n_blocks))
            orientations = np.zeros((m, n_blocks, 4))
            orientations[..., 2], orientations[..., 3] = np.sin(yaw / 2), np.cos(yaw / 2)
            batch = RolloutBatch(sizes, masses, frictions, positions, orientations, rest)
            a, b = kept.rollout(batch), fresh.rollout(batch)
            np.testing.assert_array_equal(a.displacement, b.displacement)  # bit for bit
            np.testing.assert_array_equal(a.tilt_deg, b.tilt_deg)
            compared += m
    assert compared == 300
