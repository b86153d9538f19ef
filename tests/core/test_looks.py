"""Several looks and wire priors against the conjugate closed form (toy transition)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_ppm.core.queries import Defaults, stability_query
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Limits, Noise, Tower
from cobra_ppm.errors import InvalidInput

from .toys import PlacementWindowSimulator, ThresholdSimulator

SIGMA_X = 0.01  # observation sigma on x, m (y and z differ: the model is per axis)
CUT = 0.0
N = 20_000
BIG = Defaults(limits=Limits(max_samples=N))
LOOK_X = (0.006, -0.002, 0.011, 0.001)  # the bottom block's x in four looks


def phi(x: float) -> float:
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def look(x: float, blocks: int = 1) -> Tower:
    return Tower(tuple(Block((x, 0.0, 0.0375 + 0.075 * i)) for i in range(blocks)))


def noise() -> Noise:
    return Noise((SIGMA_X, 0.002, 0.003), (0.0, 0.0, 0.0), (0.0157,) * 3, (0.0, 0.0, 0.0))


def tolerance(p: float, n_eff: float) -> float:
    return 4 * math.sqrt(max(p * (1 - p), 1e-4) / n_eff)


def reasoner() -> Reasoner:
    return Reasoner(defaults=BIG, simulator=ThresholdSimulator(CUT))


def test_four_looks_match_the_closed_form_posterior_with_equal_weights():
    result = reasoner().stability(
        observations=[look(x) for x in LOOK_X], samples=N, seed=21, noise=noise()
    )
    k = len(LOOK_X)
    exact = phi((np.mean(LOOK_X) - CUT) / (SIGMA_X / math.sqrt(k)))
    one_look = phi((LOOK_X[0] - CUT) / SIGMA_X)
    assert result.ess == pytest.approx(N, rel=1e-9)
    assert abs(result.p_stable - exact) < tolerance(exact, N)
    assert abs(exact - one_look) > 0.05  # the looks really changed the answer


def test_one_look_in_observations_is_the_tower_request_bit_for_bit():
    r = reasoner()
    a = r.stability(look(0.004), samples=500, seed=5, noise=noise())
    b = r.stability(observations=[look(0.004)], samples=500, seed=5, noise=noise())
    assert (a.p_stable, a.ess, a.interval) == (b.p_stable, b.ess, b.interval)


def test_a_1mm_wire_prior_is_the_conjugate_posterior_and_keeps_the_ess():
    prior_x, prior_sigma = -0.0015, 0.001
    prior = [{"block": 0, "mean": [prior_x, 0.0], "sigma": [prior_sigma, prior_sigma]}]
    result = reasoner().stability(
        observations=[look(x) for x in LOOK_X], prior=prior, samples=N, seed=22, noise=noise()
    )
    precision = len(LOOK_X) / SIGMA_X**2 + 1 / prior_sigma**2
    mean = (sum(LOOK_X) / SIGMA_X**2 + prior_x / prior_sigma**2) / precision
    exact = phi((mean - CUT) * math.sqrt(precision))
    assert result.ess == pytest.approx(N, rel=1e-9)
    assert abs(result.p_stable - exact) < tolerance(exact, N)
    assert exact < 0.2  # the tight prior, not the looks (mean x > 0), decides


def test_next_best_action_takes_observations_and_centres_the_grid_on_their_mean():
    sim = PlacementWindowSimulator(0.01)
    r = Reasoner(simulator=sim)
    looks = [look(x, blocks=2) for x in (0.004, -0.002, 0.001)]
    result = r.next_best_action(observations=looks, samples=40, seed=3, grid=(3, 3))
    assert result.baseline.x == pytest.approx(np.mean([0.004, -0.002, 0.001]))
    assert len(result.candidates) == 9
    assert result.ess == pytest.approx(40, rel=1e-9)


def body(**fields):
    return {"samples": 10, "seed": 1, **fields}


def tower_dict(blocks: int = 2) -> dict:
    return look(0.0, blocks).to_dict()


@pytest.mark.parametrize(
    ("fields", "field", "words"),
    [
        ({"tower": tower_dict(), "observations": [tower_dict()]}, "observations", "not both"),
        ({}, "tower", "is required"),
        ({"observations": []}, "observations", "1 to 32"),
        ({"observations": [tower_dict()] * 33}, "observations", "1 to 32"),
        ({"observations": "x"}, "observations", "list of towers"),
        (
            {"observations": [tower_dict(), tower_dict(), tower_dict(3)]},
            "observations[2].blocks",
            "same 2 blocks",
        ),
        (
            {"observations": [tower_dict(), {"blocks": [{"position": [0, 0, "a"]}]}]},
            "observations[1].blocks[0].position[2]",
            "number",
        ),
        ({"tower": tower_dict(), "prior": {}}, "prior", "list"),
        (
            {"tower": tower_dict(), "prior": [{"block": 2, "mean": [0, 0], "sigma": [1e-3] * 2}]},
            "prior[0].block",
            "0 to 1",
        ),
        (
            {
                "tower": tower_dict(),
                "prior": [{"block": 0, "mean": [0, 0, 0], "sigma": [1e-3] * 2}],
            },
            "prior[0].mean",
            "2 components",
        ),
        (
            {"tower": tower_dict(), "prior": [{"block": 0, "mean": [0, 0], "sigma": [1e-3, -1]}]},
            "prior[0].sigma[1]",
            "positive",
        ),
        (
            {"tower": tower_dict(), "prior": [{"block": 0, "mean": [0, 0]}]},
            "prior[0].sigma",
            "required",
        ),
        (
            {
                "tower": tower_dict(),
                "prior": [{"block": 0, "mean": [0, 0], "sigma": [1e-3] * 2, "z": 1}],
            },
            "prior[0].z",
            "unknown",
        ),
        (
            {
                "tower": tower_dict(),
                "prior": [{"block": 1, "mean": [0, 0], "sigma": [1e-3] * 2}] * 2,
            },
            "prior[1].block",
            "already",
        ),
    ],
)
def test_bad_looks_and_priors_name_the_field(fields, field, words):
    with pytest.raises(InvalidInput) as caught:
        stability_query(body(**fields))
    assert caught.value.field == field
    assert words in str(caught.value)
