"""Tower generators and the world's noise: reproducible, and the spread they claim."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_ppm.evaluation.mujoco_engine import MuJoCoSimulator
from cobra_ppm.evaluation.noise import (
    TABLE_I_ACTION_SIGMA,
    TABLE_I_OBSERVATION_SIGMA,
    WorldNoise,
    model_noise,
    placement_sigma,
)
from cobra_ppm.evaluation.towers import column, random_tower, standing_tower, stands


def test_random_towers_are_seated_cubes_and_reproducible() -> None:
    a = random_tower(np.random.default_rng(7), 3, 0.02)
    b = random_tower(np.random.default_rng(7), 3, 0.02)
    assert a == b
    assert a.blocks[0].position[:2] == (0.0, 0.0)
    assert [blk.position[2] for blk in a.blocks] == pytest.approx([0.0375, 0.1125, 0.1875])


def test_standing_tower_is_redrawn_until_it_stands() -> None:
    sim = MuJoCoSimulator()
    tower = standing_tower(np.random.default_rng(0), 2, 0.05, sim)
    assert stands(tower, sim)
    assert not stands(column(np.array([[0.0, 0.0], [0.05, 0.0]])), sim)


def test_model_noise_is_the_paper_average_or_table_one() -> None:
    iso = model_noise("isotropic")
    assert iso.observation_sigma == pytest.approx((0.00469,) * 3)
    assert iso.action_sigma == pytest.approx((0.0157,) * 3)
    aniso = model_noise("anisotropic")
    assert aniso.observation_sigma == TABLE_I_OBSERVATION_SIGMA
    assert aniso.action_sigma == TABLE_I_ACTION_SIGMA
    assert np.mean(TABLE_I_OBSERVATION_SIGMA) == pytest.approx(0.00469, abs=1e-5)
    assert np.mean(TABLE_I_ACTION_SIGMA) == pytest.approx(0.0157, abs=5e-5)  # paper rounds
    assert placement_sigma("none") == (0.0, 0.0, 0.0)


def test_perception_noise_has_table_one_spread_per_axis() -> None:
    world = WorldNoise()
    tower = column(np.zeros((1, 2)))
    rng = np.random.default_rng(11)
    seen = np.array([world.perceive(tower, rng).blocks[0].position for _ in range(4000)])
    errors = seen - np.array(tower.blocks[0].position)
    assert errors.std(axis=0) == pytest.approx(TABLE_I_OBSERVATION_SIGMA, rel=0.05)
    assert np.abs(errors.mean(axis=0)).max() < 5e-4


def test_placements_are_the_command_plus_placement_noise() -> None:
    world = WorldNoise(action_sigma=TABLE_I_ACTION_SIGMA)
    placed = world.place((0.01, -0.02), 5000, np.random.default_rng(3))
    assert placed.mean(axis=0) == pytest.approx([0.01, -0.02, 0.0], abs=1e-3)
    assert placed.std(axis=0) == pytest.approx(TABLE_I_ACTION_SIGMA, rel=0.05)
