"""The MuJoCo ground truth: textbook towers get textbook verdicts."""

from __future__ import annotations

import numpy as np

from cobra_ppm.core.physics import RolloutBatch
from cobra_ppm.evaluation.mujoco_engine import MuJoCoSimulator

EDGE = 0.075


def column(offsets_x: list[float]) -> RolloutBatch:
    """One start state: cubes stacked with the given x offset of each on the one below."""
    n = len(offsets_x)
    x = np.cumsum(offsets_x)
    positions = np.stack([x, np.zeros(n), EDGE / 2 + EDGE * np.arange(n)], axis=-1)[None]
    orientations = np.tile([0.0, 0.0, 0.0, 1.0], (1, n, 1))
    return RolloutBatch(
        np.full((n, 3), EDGE),
        np.full(n, 0.1),
        np.full(n, 0.6),
        positions,
        orientations,
        positions.copy(),
    )


def test_aligned_cubes_stand_and_barely_move() -> None:
    result = MuJoCoSimulator().rollout(column([0.0, 0.0, 0.0]))
    assert bool(result.stable[0])
    assert result.displacement[0] < 0.001
    assert result.tilt_deg[0] < 0.5


def test_five_centimetre_overhang_topples() -> None:
    result = MuJoCoSimulator().rollout(column([0.0, 0.05]))
    assert not bool(result.stable[0])
    assert result.tilt_deg[0] > 45.0


def test_tipping_offset_is_close_to_the_rigid_body_edge() -> None:
    sim = MuJoCoSimulator()
    assert bool(sim.rollout(column([0.0, 0.036])).stable[0])
    assert not bool(sim.rollout(column([0.0, 0.039])).stable[0])


def test_rollout_does_not_depend_on_what_ran_before() -> None:
    sim = MuJoCoSimulator()
    first = sim.rollout(column([0.0, 0.02, 0.01]))
    sim.rollout(column([0.0, 0.05, 0.0]))
    again = sim.rollout(column([0.0, 0.02, 0.01]))
    assert first.displacement[0] == again.displacement[0]
