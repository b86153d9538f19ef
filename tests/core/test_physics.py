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
