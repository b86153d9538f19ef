"""The fast path's envelope: shortcuts only where they were measured, the full horizon elsewhere."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from cobra_ppm.bench import envelope_fidelity as ef
from cobra_ppm.core.envelope import (
    DEFAULT_ENVELOPE,
    MEASURED_WORLD,
    EarlyStop,
    Scale,
    ScreenThresholds,
)
from cobra_ppm.core.geometry import placement_batch, stability_batch
from cobra_ppm.core.queries import Defaults
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Limits, Noise, PhysicsConfig, PlacedBlock, Tower

from .pool import submit_all

BIG = Defaults(limits=Limits(max_samples=1000))


def both(tower: Tower, physics: PhysicsConfig | None = None, **options):
    """The same stability query in both modes, on the same samples."""
    answers = {}
    for mode in ("fast", "reference"):
        with Reasoner(defaults=BIG, physics=physics, mode=mode) as reasoner:
            answers[mode] = reasoner.stability(tower, **options)
    return answers["fast"], answers["reference"]


# the three cases an outside check measured (200 samples each): the fast path used to
# answer 0.185 / 0.490 / 0.30 where the reference said 0.645 / 0.110 / 0.34
CENTIMETRE_CUBES = Tower(
    (
        Block((0.0, 0.0, 0.005), size=(0.01, 0.01, 0.01)),
        Block((0.003, 0.0, 0.015), size=(0.01, 0.01, 0.01)),
    )
)
HEAVY_ON_LIGHT = Tower((Block((0.0, 0.0, 0.0375), mass=0.1), Block((0.03, 0.0, 0.1125), mass=5.0)))
PAST_THE_EDGE = Tower((Block((0.0, 0.0, 0.0375)), Block((0.0405, 0.0, 0.1125))))


@pytest.mark.parametrize(
    ("tower", "physics"),
    [
        (CENTIMETRE_CUBES, None),
        (PAST_THE_EDGE, PhysicsConfig(horizon=0.25)),
    ],
    ids=["1cm-cubes", "3mm-past-edge-0.25s"],
)
def test_the_measured_cases_outside_the_envelope_take_the_full_route(tower, physics):
    fast, ref = both(tower, physics, samples=200, seed=11, return_samples=True)
    assert fast.routes.full == 200 and fast.routes.screen == fast.routes.early_stop == 0
    assert abs(fast.p_stable - ref.p_stable) <= 0.03
    # the full route is the reference's own computation: the same verdict for every sample
    assert [d.stable for d in fast.samples_detail] == [d.stable for d in ref.samples_detail]
    assert 0.0 < ref.p_stable < 1.0  # not a trivial case


def test_a_heavy_block_on_a_light_one_takes_the_general_rule_and_agrees():
    # 50x heavier on top: outside the calibrated world, inside the robot's (ROBOT_WORLD)
    fast, ref = both(HEAVY_ON_LIGHT, samples=200, seed=11, return_samples=True)
    # a load 50x the block under it: the screen steps aside, the early stop takes most
    assert fast.routes.screen + fast.routes.early_stop > 100
    assert [d.stable for d in fast.samples_detail] == [d.stable for d in ref.samples_detail]


def test_paper_world_queries_take_the_shortcuts():
    tower = Tower((Block((0.0, 0.0, 0.0375)), Block((0.01, 0.0, 0.1125))))
    three = Tower((*tower.blocks, Block((0.0, 0.0, 0.1875))))
    with Reasoner() as reasoner:
        answer = reasoner.stability(three, samples=50, seed=3)
        action = reasoner.next_best_action(tower, samples=20, seed=3, grid=(3, 3))
    assert answer.routes.total == 50 and answer.routes.full == 0
    assert action.routes.screen > 0.5 * action.routes.total and action.routes.full == 0


def test_a_query_outside_the_physics_or_noise_domain_gets_no_shortcut():
    paper = PhysicsConfig()
    assert DEFAULT_ENVELOPE.for_query(paper, Noise()) is not None
    assert DEFAULT_ENVELOPE.for_query(replace(paper, horizon=0.25), Noise()) is None
    assert DEFAULT_ENVELOPE.for_query(replace(paper, rate_hz=480.0), Noise()) is None
    assert DEFAULT_ENVELOPE.for_query(replace(paper, gravity=-3.7), Noise()) is None
    # the noise is judged against each batch's blocks (in block edges)
    noisy = DEFAULT_ENVELOPE.for_query(paper, Noise.isotropic(observation_sigma=0.05))
    assert noisy is not None and not noisy.where("released", _placement(0.01)).any()
    quiet = DEFAULT_ENVELOPE.for_query(paper, Noise())
    assert quiet is not None and quiet.where("released", _placement(0.01)).all()


def _placement(drop: float, *, mass: float = 0.1, yaw_deg: float = 0.0, size: float = 0.075):
    tower = Tower((Block((0.0, 0.0, 0.0375)), Block((0.0, 0.0, 0.1125))))
    half = np.radians(yaw_deg) / 2
    placed = PlacedBlock(
        size=(size,) * 3,
        mass=mass,
        orientation=(0.0, 0.0, float(np.sin(half)), float(np.cos(half))),
    )
    positions = np.array([[b.position for b in tower.blocks]])
    return placement_batch(positions, tower, placed, np.array([[0.0, 0.0, drop]]), PhysicsConfig())


def test_the_domain_of_each_shortcut_is_checked_per_batch_and_per_sample():
    inside = _placement(0.01)
    assert DEFAULT_ENVELOPE.where("released", inside).tolist() == [True]
    assert DEFAULT_ENVELOPE.where("released", _placement(0.08)).tolist() == [False]  # drop
    assert DEFAULT_ENVELOPE.where("released", _placement(0.01, mass=5.0)).tolist() == [False]
    assert DEFAULT_ENVELOPE.where("released", _placement(0.01, yaw_deg=20)).tolist() == [False]
    assert DEFAULT_ENVELOPE.where("released", _placement(0.01, size=0.02)).tolist() == [False]
    # inside the sizes, but cubes of two sizes in one tower were never measured
    assert DEFAULT_ENVELOPE.where("released", _placement(0.01, size=0.1)).tolist() == [False]
    # a box turned a quarter turn has the same footprint only if square: a cube passes
    assert DEFAULT_ENVELOPE.where("released", _placement(0.01, yaw_deg=90)).tolist() == [False]
    tilted = Tower((Block((0.0, 0.0, 0.0375), orientation=(0.0, 0.0175, 0.0, 0.99985)),))
    batch = stability_batch(np.array([[[0.0, 0.0, 0.0375]]]), tilted)
    assert DEFAULT_ENVELOPE.where("screen", batch).tolist() == [False]  # 2° off flat


def test_info_reports_the_envelope_as_json():
    document = json.loads(json.dumps(DEFAULT_ENVELOPE.as_dict()))
    assert document["screen"]["block_size"] == [
        MEASURED_WORLD.block_size.low,
        MEASURED_WORLD.block_size.high,
    ]
    assert document["early_stop"]["horizon"] == [2.0, 5.0]
    assert document["stop_rule"]["rest_window"] == 0.015
    assert document["thresholds_recorded_at"] == {"edge": 0.075, "gravity": -9.81}


def test_thresholds_scale_with_the_block_edge_and_are_the_recorded_ones_at_7_5_cm():
    assert Scale.of(0.075) == Scale() and Scale.of_batch(_placement(0.01)) == Scale()
    assert DEFAULT_ENVELOPE.stop_rule.scaled(Scale()) is DEFAULT_ENVELOPE.stop_rule
    four = Scale.of(0.3)  # 4 edges: lengths x 4, times x 2
    assert four.length == pytest.approx(4.0) and four.time == pytest.approx(2.0)
    screen = ScreenThresholds().scaled(four)
    assert screen.stable_margin == pytest.approx(0.01)
    assert screen.stable_margin_drop == pytest.approx(0.024)
    assert screen.top_stable_margin == math.inf  # measured not to carry over: closed
    rule = EarlyStop().scaled(four)
    assert rule.rest_window == pytest.approx(0.03) and rule.min_time == pytest.approx(0.1)
    assert rule.rest_linear == pytest.approx(0.02) and rule.rest_angular == pytest.approx(0.015)
    assert rule.fall_move == pytest.approx(0.032) and rule.fall_tilt == 7.0
    assert Scale.of(0.3, gravity=-9.81 / 4).time == pytest.approx(4.0)  # √(L/g)


def test_a_tower_of_30_cm_cubes_takes_the_scaled_shortcuts_and_agrees_with_the_reference():
    k = 4.0
    big = Tower(
        tuple(
            Block((0.01 * k * j, 0.0, 0.0375 * k * (2 * j + 1)), size=(0.3,) * 3, mass=6.4)
            for j in range(3)
        )
    )
    noise = Noise.isotropic(0.0047 * k, 0.0157 * k)
    fast, ref = both(big, samples=60, seed=5, noise=noise, return_samples=True)
    assert fast.routes.full == 0 and fast.routes.screen > 30
    assert [d.stable for d in fast.samples_detail] == [d.stable for d in ref.samples_detail]


# regions that lie wholly outside the envelope (physics settings that no shortcut was
# measured on); blocks of 1-3 cm, friction 0.2-1, masses and the others are the general
# rule's (ROBOT_WORLD) where they lie inside it
OUTSIDE = ("rate",)


@pytest.fixture(scope="module")
def outside(cpu_pool):
    return submit_all(cpu_pool, ef.region_fidelity, list(OUTSIDE), samples=12, grid=(2, 2), seed=5)


@pytest.mark.parametrize("region", OUTSIDE)
def test_outside_the_envelope_fast_equals_reference_sample_for_sample(region, outside):
    """Bounded version of ``cobra-ppm bench --only envelope``: one random query per region."""
    result = outside[region].result()
    assert result.compared == 12 + 5 * 12  # stability, and a 2 x 2 grid with its baseline
    assert result.agreement == 1.0 and result.max_dp == 0.0
    assert result.routes["screen"] == result.routes["early_stop"] == 0  # no shortcut taken


# regions inside the envelope, or partly inside it (horizons 0.25-4 s)
# (the general rule's regions are held per robot-scene family: tests/core/test_scenes.py)
INSIDE = ["paper", "drops", "noise", "large", "widened", "horizon", "long"]


# the long-horizon regions at 12 samples: their reference (up to 4 s simulated per sample)
# is most of this file's time; more is the benchmark's size
SAMPLES = {"horizon": 12, "long": 12}


@pytest.fixture(scope="module")
def inside(cpu_pool):
    """Every region's query, queued at once on the two-process pool (tests/core/conftest)."""
    return {
        region: cpu_pool.submit(
            ef.region_fidelity, region, 1, samples=SAMPLES.get(region, 20), grid=(3, 3), seed=5
        )
        for region in INSIDE
    }


@pytest.mark.parametrize("region", INSIDE)
def test_where_shortcuts_apply_fast_agrees_with_reference(region, inside):
    """One random query per region at 20 samples (12 for the long horizons) on a 3 x 3
    grid (200 verdicts): no cell more than one sample off the reference, and at most 2 %
    of the verdicts differing (a query alone can differ on 1 %: 4 of 400 on the first
    paper tower at 40 samples; here paper and large differ on 3 of 200). The issue's bar
    (>= 99.5 % over many towers, no query off by more than 0.03) is the benchmark's, at
    its size: ``cobra-ppm bench --only envelope --envelope-towers 8``,
    docs/calibration.md."""
    samples = SAMPLES.get(region, 20)
    result = inside[region].result()
    assert result.compared == samples + 9 * samples  # the baseline is the grid's middle cell
    assert result.agreement >= 0.98
    assert result.max_dp <= 1 / samples + 1e-9
