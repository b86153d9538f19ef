"""Next-best-action selection through the real PyBullet model, and the decision rule."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_ppm.core.decision import TIE, select_action
from cobra_ppm.core.geometry import candidate_grid
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Tower

OFFSET = Tower((Block((0.0, 0.0, 0.0375)), Block((0.03, 0.0, 0.1125))))


@pytest.fixture(scope="module")
def offset_answer():
    with Reasoner() as reasoner:
        return reasoner.next_best_action(OFFSET, samples=30, seed=7)


def test_chosen_placement_is_a_counterweight_on_the_minus_x_side(offset_answer):
    assert offset_answer.action.x < 0.03 - 0.005
    assert offset_answer.feasible


def test_centre_baseline_is_less_likely_to_stand_than_the_chosen_action(offset_answer):
    assert offset_answer.baseline.x == pytest.approx(0.03)
    assert offset_answer.baseline.p_stable < offset_answer.action.p_stable


def test_answer_holds_every_candidate_and_a_consistent_stable_set(offset_answer):
    assert len(offset_answer.candidates) == 25
    p = np.array([c.p_stable for c in offset_answer.candidates])
    chosen = list(offset_answer.stable_set)
    assert chosen and all(p[i] >= 0.8 - TIE for i in chosen)
    assert max(p) - min(p[chosen]) <= 0.2 + 1e-9
    centroid = np.mean(
        [[offset_answer.candidates[i].x, offset_answer.candidates[i].y] for i in chosen], axis=0
    )
    assert offset_answer.action.x == pytest.approx(centroid[0])
    assert offset_answer.action.y == pytest.approx(centroid[1])


def test_decision_rule_takes_the_centroid_of_the_near_best_set():
    candidates = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    selection = select_action(candidates, np.array([0.95, 0.9, 0.7, 0.85]), 0.8, 0.1)
    assert selection.feasible
    assert selection.best_index == 0
    assert selection.stable_set == (0, 1, 3)
    assert selection.action_xy == pytest.approx((4 / 3, 0.0))


def uniform_phi(stable_rows: list[list[bool]]) -> np.ndarray:
    """Φ of each row on equal weights, summed as the model sums (sample order)."""
    stable = np.array(stable_rows, dtype=float)
    weights = np.full(stable.shape[1], 1.0 / stable.shape[1])
    return stable @ weights


def test_a_cell_at_tau_as_a_fraction_is_in_the_stable_set_whatever_the_rounding():
    # 24 of 30 samples stable is Φ = 0.8 = τ_stable, summed to 0.7999999999999999
    p = uniform_phi([[True] * 24 + [False] * 6, [True] * 20 + [False] * 10])
    assert p[0] < 0.8 and abs(p[0] - 0.8) < 1e-15
    selection = select_action(np.array([[0.0, 0.0], [1.0, 0.0]]), p, 0.8, 0.2)
    assert selection.feasible and selection.stable_set == (0,)
    # and τ_cluster likewise: 18 of 30 is exactly 0.2 below 24 of 30
    p = uniform_phi([[True] * 30, [True] * 24 + [False] * 6])
    assert select_action(np.array([[0.0, 0.0], [1.0, 0.0]]), p, 0.8, 0.2).stable_set == (0, 1)


def test_of_candidates_tied_as_fractions_the_one_nearest_the_centre_is_best():
    # 45 of 50 stable at different samples: the same fraction, summed to different last
    # bits (0.8999999999999999, 0.9, 0.9000000000000002 all occur)
    grid = np.array([[x, y] for y in (-1.0, 0.0, 1.0) for x in (-1.0, 0.0, 1.0)])
    tied = [0.9, np.nextafter(0.9, 1.0), np.nextafter(0.9, 0.0)]
    for cells in ([0, 4, 8], [8, 4, 0], [2, 8, 4]):  # a corner, the middle, a corner
        for order in ([0, 1, 2], [2, 1, 0], [1, 2, 0]):
            p = np.full(9, 0.1)
            p[cells] = [tied[i] for i in order]
            selection = select_action(grid, p, 0.95, 0.2)  # infeasible: the argmax
            assert not selection.feasible and selection.best_index == 4  # the middle
            selection = select_action(grid, p, 0.8, 0.0)  # feasible: every tied cell
            assert selection.best_index == 4 and selection.stable_set == tuple(sorted(cells))
    # equally far from the centre: the first in grid order, whatever the rounding
    for order in ([0, 1], [1, 0]):
        p = np.full(9, 0.1)
        p[[1, 3]] = [tied[i] for i in order]
        assert select_action(grid, p, 0.95, 0.2).best_index == 1


def test_decision_rule_falls_back_to_the_argmax_when_nothing_reaches_tau():
    candidates = np.array([[0.0, 0.0], [1.0, 1.0]])
    selection = select_action(candidates, np.array([0.3, 0.6]), 0.8, 0.2)
    assert not selection.feasible
    assert selection.best_index == 1
    assert selection.stable_set == ()
    assert selection.action_xy == (1.0, 1.0)


def test_infeasible_query_still_answers_with_every_candidate():
    hopeless = Tower((Block((0.0, 0.0, 0.0375)), Block((0.07, 0.0, 0.1125))))
    with Reasoner() as reasoner:
        answer = reasoner.next_best_action(hopeless, samples=8, seed=2, grid=(2, 2))
    assert not answer.feasible
    assert len(answer.candidates) == 4
    assert answer.stable_set == ()
    assert answer.action.p_stable == pytest.approx(max(c.p_stable for c in answer.candidates))


def test_grid_lies_in_the_top_blocks_own_frame():
    yaw = np.pi / 4
    top = Block((0.1, 0.2, 0.0375), orientation=(0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)))
    grid = candidate_grid(top, (3, 1))
    step = 0.075 / 3
    expected = np.array(
        [[0.1 + k * step * np.cos(yaw), 0.2 + k * step * np.sin(yaw)] for k in (-1, 0, 1)]
    )
    np.testing.assert_allclose(grid, expected, atol=1e-12)


def test_a_centroid_below_tau_stable_gives_way_to_the_best_cell():
    """A stable set in two lobes: its centroid falls in the gap between them."""
    from cobra_ppm.core.physics import Routes
    from cobra_ppm.core.procedure import drive, next_best_action
    from cobra_ppm.core.queries import action_query

    def decide_next_best_action(query, evaluate):
        return drive(next_best_action(query), evaluate, sample=None)

    tower = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.0, 0.0, 0.1125]}]}
    query = action_query({"tower": tower, "grid": [5, 1], "samples": 10, "seed": 1})

    def two_lobes(q, points):
        # high at both ends of the grid along x, low in the middle (the centroid's x = 0)
        p = np.where(np.abs(points[:, 0]) > 0.01, 0.95, 0.1)
        p[points[:, 0] > 0.025] = 0.97  # the best cell: the +x end
        return p, 10.0, Routes(screen=len(points) * 10)

    answer = decide_next_best_action(query, two_lobes)
    assert answer.feasible and answer.stable_set == (0, 1, 3, 4)
    assert answer.chosen_by == "best"
    assert (answer.action.x, answer.action.y) == (answer.best.x, answer.best.y)
    assert answer.action.p_stable == 0.97 and answer.to_dict()["chosen_by"] == "best"

    def one_lobe(q, points):
        return np.where(points[:, 0] > 0.0, 0.95, 0.1), 10.0, Routes(screen=len(points) * 10)

    answer = decide_next_best_action(query, one_lobe)
    assert answer.chosen_by == "centroid" and answer.action.p_stable == 0.95
