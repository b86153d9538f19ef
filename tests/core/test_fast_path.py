"""The fast path (screen + early stop) against the reference, on the same samples."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_ppm.bench.workload import action_fidelity_one, stability_fidelity_one, stability_towers
from cobra_ppm.core.envelope import DEFAULT_ENVELOPE
from cobra_ppm.core.geometry import placement_batch, stability_batch
from cobra_ppm.core.physics import RolloutBatch, RolloutOptions
from cobra_ppm.core.support import _margins_general, contact_margins, static_margins
from cobra_ppm.core.types import Block, PhysicsConfig, PlacedBlock, Tower

CUBE = 0.075


def tower(*xs: float) -> Tower:
    return Tower(tuple(Block((x, 0.0, CUBE / 2 + CUBE * k)) for k, x in enumerate(xs)))


def margin_of(t: Tower) -> float:
    positions = np.array([[b.position for b in t.blocks]])
    return float(static_margins(stability_batch(positions, t))[0])


def test_static_margin_of_textbook_towers():
    assert margin_of(tower(0.0, 0.0, 0.0)) == pytest.approx(CUBE / 2)
    assert margin_of(tower(0.0, 0.0, 0.05)) == pytest.approx(CUBE / 2 - 0.05)  # 1.25 cm out
    # blocks 1 and 2 have their joint centre of mass at x = 4.5 cm, past the 3.75 cm edge
    # of their support (the overlap of blocks 0 and 1): 7.5 mm outside
    assert margin_of(tower(0.0, 0.03, 0.06)) == pytest.approx(-0.0075)


def test_vectorised_margins_equal_polygon_clipping():
    rng = np.random.default_rng(0)
    t = tower(0.0, 0.0, 0.0)
    positions = np.array([[b.position for b in t.blocks]]).repeat(200, 0)
    positions[..., :2] += rng.normal(0, 0.03, (200, 3, 2))
    batch = stability_batch(positions, t)
    w = batch.rest_positions[..., :2] * batch.masses[None, :, None]
    above = np.cumsum(w[:, ::-1], 1)[:, ::-1] / np.cumsum(batch.masses[::-1])[::-1][None, :, None]
    general = _margins_general(batch.rest_positions, batch.sizes, batch.orientations, above)
    fast = contact_margins(batch)  # every contact, not only the narrowest
    assert fast.shape == general.shape == (200, 3)
    np.testing.assert_array_equal(static_margins(batch), fast.min(axis=1))
    finite = np.isfinite(general)
    np.testing.assert_allclose(fast[finite], general[finite], atol=1e-12)
    assert np.array_equal(np.isinf(fast), np.isinf(general))


def test_released_block_is_judged_on_its_rest_pose():
    t = tower(0.0, 0.0)
    positions = np.array([[b.position for b in t.blocks]])
    batch = placement_batch(
        positions, t, PlacedBlock(), np.array([[0.0, 0.0, 0.02]]), PhysicsConfig()
    )
    assert batch.positions[0, 2, 2] == pytest.approx(0.1875 + 0.002 + 0.02)
    assert batch.rest_positions[0, 2, 2] == pytest.approx(0.1875)
    assert static_margins(batch)[0] == pytest.approx(CUBE / 2)
    assert isinstance(batch, RolloutBatch)


def test_fast_stability_agrees_with_the_reference_sample_by_sample():
    rows = [stability_fidelity_one(t, 30, 100 + i) for i, t in enumerate(stability_towers(4))]
    agreement = sum(r["agree"] for r in rows) / sum(r["n"] for r in rows)
    assert agreement >= 0.995
    assert np.mean([r["dp"] for r in rows]) <= 0.01


def test_fast_next_best_action_agrees_with_the_reference():
    t = Tower((Block((0.0, 0.0, 0.0375)), Block((0.012, -0.006, 0.1125))))
    row = action_fidelity_one(t, 10, 3, (3, 3))
    assert row["n"] == 9 * 10  # 9 candidates (the middle one is the baseline), 10 samples
    assert row["agree"] / row["n"] >= 0.995
    assert np.mean(row["dp"]) <= 0.01
    assert row["action_mm"] <= 3.0


@pytest.mark.parametrize("mode", ["fast", "reference"])
def test_shares_of_the_work_merge_into_the_unsplit_answer(mode):
    from cobra_ppm.core.reasoner import Reasoner
    from cobra_ppm.core.split import StaticShare, merge_parts

    t = Tower((Block((0.0, 0.0, 0.0375)), Block((0.012, -0.006, 0.1125))))
    samples = 12 if mode == "fast" else 4
    with Reasoner(mode=mode) as reasoner:
        query = reasoner.action_query(t, samples=samples, seed=5, grid=(3, 3))
        points = np.array([[0.0, 0.0], [0.03, 0.02], [-0.035, 0.0], [0.01, -0.03]])
        whole = reasoner.candidate_part(query, points)
        parts = [reasoner.candidate_part(query, points, StaticShare(k, 3)) for k in range(3)]
        p_whole = merge_parts([whole])
    assert whole.decided.all()
    # each share left to the others some samples it would otherwise have simulated ...
    assert all(p.decided.any() and not p.decided.all() for p in parts)
    # ... and together they decided each sample once, with the same verdicts
    assert np.array_equal(np.logical_or.reduce([p.decided for p in parts]), whole.decided)
    assert np.array_equal(np.logical_or.reduce([p.stable for p in parts]), whole.stable)
    p_split = merge_parts(parts)
    assert np.array_equal(p_split[0], p_whole[0]) and p_split[1] == p_whole[1]
    assert p_split[2] == p_whole[2]  # the same routes: no sample counted twice
    assert p_split[2].total == points.shape[0] * samples
    with pytest.raises(RuntimeError, match="undecided"):
        merge_parts(parts[:2])


@pytest.mark.parametrize(("edge", "cells"), [(0.075, 5), (0.05, 3), (0.1, 3), (0.03, 9), (0.12, 9)])
def test_an_odd_grid_scores_the_centre_baseline_once(edge, cells):
    from cobra_ppm.core.geometry import candidate_grid
    from cobra_ppm.core.procedure import distinct

    top = Block(
        (0.0123, -0.0071, 0.1125),
        size=(edge, edge, 0.075),
        orientation=(0.0, 0.0, 0.38268343, 0.92387953),
    )
    grid = candidate_grid(top, (cells, cells))
    points = np.vstack([grid, np.array(top.position[:2])[None]])
    unique, inverse = distinct(points)
    middle = cells * cells // 2
    assert len(unique) == cells * cells and inverse[-1] == middle  # the block's centre
    assert np.array_equal(unique[inverse], points)
    even = np.vstack([candidate_grid(top, (4, 4)), np.array(top.position[:2])[None]])
    assert len(distinct(even)[0]) == 17


FAST = RolloutOptions(DEFAULT_ENVELOPE)


class _NoPhysics:
    config = PhysicsConfig()

    def rollout(self, batch, options=None):
        raise AssertionError(f"{batch.count} states were sent to the physics engine")


@pytest.mark.parametrize(
    ("offset", "lift", "stands"),
    [
        (CUBE / 2 - 0.005, 0.01, True),  # own contact narrowest, 5 mm in, 1.2 cm drop
        (CUBE / 2 - 0.0005, 0.003, False),  # own contact narrowest, 0.5 mm in, low drop
        (CUBE / 2 - 0.0005, 0.03, False),  # 0.5 mm in, dropped from 3.2 cm
    ],
)
def test_the_screen_decides_clear_released_blocks_without_physics(offset, lift, stands):
    from cobra_ppm.core.screen import ScreenedSimulator

    t = tower(0.0, 0.0)
    positions = np.array([[b.position for b in t.blocks]])
    batch = placement_batch(
        positions, t, PlacedBlock(), np.array([[offset, 0.0, lift]]), PhysicsConfig()
    )
    result = ScreenedSimulator(_NoPhysics()).rollout(batch, FAST)
    assert bool(result.stable[0]) is stands and result.steps[0] == 0


@pytest.mark.parametrize(("lift", "decided"), [(0.01, True), (0.003, False)])
def test_a_high_drop_onto_a_nearly_toppling_sub_stack_falls(lift, decided):
    from cobra_ppm.core.screen import ScreenedSimulator

    # block 1 at 3.9 cm, the placed block 4 mm back: their joint centre of mass is
    # 0.5 mm inside block 0's edge (the narrowest contact); only a drop of >= 1 cm
    # (clearance 2 mm + lift) is decided, as a fall
    t = tower(0.0, 0.039)
    positions = np.array([[b.position for b in t.blocks]])
    batch = placement_batch(
        positions, t, PlacedBlock(), np.array([[0.035, 0.0, lift]]), PhysicsConfig()
    )
    assert np.argmin(contact_margins(batch)[0]) == 1
    assert contact_margins(batch)[0, 1] == pytest.approx(0.0005)
    if decided:
        result = ScreenedSimulator(_NoPhysics()).rollout(batch, FAST)
        assert not result.stable[0] and result.steps[0] == 0
    else:
        with pytest.raises(AssertionError, match="1 states were sent"):
            ScreenedSimulator(_NoPhysics()).rollout(batch, FAST)


def test_the_screen_leaves_a_released_block_with_a_narrow_base_to_physics():
    from cobra_ppm.core.screen import ScreenedSimulator

    # block 1 at 3.6 cm, the placed block 3 mm back: their joint centre of mass is 3 mm
    # inside block 0's edge, the narrowest contact, and that is left to PyBullet
    t = tower(0.0, 0.036)
    positions = np.array([[b.position for b in t.blocks]])
    batch = placement_batch(
        positions, t, PlacedBlock(), np.array([[0.033, 0.0, 0.01]]), PhysicsConfig()
    )
    assert contact_margins(batch)[0] == pytest.approx([0.0145, 0.003, CUBE / 2 - 0.003])
    with pytest.raises(AssertionError, match="1 states were sent"):
        ScreenedSimulator(_NoPhysics()).rollout(batch, FAST)
