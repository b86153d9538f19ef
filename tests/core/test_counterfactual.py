"""Counterfactual queries (SPEC §8) against closed forms, through the Reasoner's code path.

The SCM: one perceived block at z; S_x ~ N(z_x, σ_Z) given z (flat prior); the block
is placed at a + W_A with W_A ~ N(0, σ_A); the toy simulator's verdict is "stood" iff
D = a + W_x − S_x < c. Every counterfactual of that SCM is a Gaussian integral over
(S_x, W_x), computed here by quadrature on a fine grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_ppm.core.counterfactual import Posterior, posterior_positions
from cobra_ppm.core.queries import Defaults, counterfactual_query
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Limits, Noise, Tower
from cobra_ppm.errors import InvalidInput
from tests.core.toys import PlacementThresholdSimulator

SIGMA_Z, SIGMA_A, CUT = 0.01, 0.01, 0.01
Z_X = 0.004  # where the block was seen
TOWER = Tower((Block((Z_X, 0.0, 0.0375)),))
NOISE = Noise.isotropic(SIGMA_Z, SIGMA_A)
LIMITS = Limits(max_samples=20_000)


class Quadrature:
    """Expectations over (S_x, W_x) given z, on a grid of ±8 σ."""

    def __init__(self, n: int = 1601) -> None:
        s = Z_X + SIGMA_Z * np.linspace(-8, 8, n)
        w = SIGMA_A * np.linspace(-8, 8, n)
        self.s, self.w = np.meshgrid(s, w, indexing="ij")
        density = np.exp(-0.5 * ((self.s - Z_X) / SIGMA_Z) ** 2 - 0.5 * (self.w / SIGMA_A) ** 2)
        self.density = density / density.sum()

    def stood(self, aim: np.ndarray | float, w: np.ndarray | None = None) -> np.ndarray:
        return (aim + (self.w if w is None else w) - self.s) < CUT

    def given(self, evidence: np.ndarray, likelihood: np.ndarray | float = 1.0) -> np.ndarray:
        weight = self.density * evidence * likelihood
        return weight / weight.sum()


def reasoner(cut: float = CUT, **defaults: object) -> Reasoner:
    return Reasoner(
        defaults=Defaults(noise=NOISE, limits=LIMITS, **defaults),  # type: ignore[arg-type]
        simulator=PlacementThresholdSimulator(cut),
        mode="reference",
    )


def within(estimate: float, exact: float, p: float, ess: float) -> None:
    se = math.sqrt(max(p * (1 - p), 1e-4) / ess)
    assert abs(estimate - exact) <= 4 * se, (estimate, exact, se)


@pytest.mark.parametrize("stood", [False, True])
def test_counterfactual_matches_the_closed_form_in_every_cell_and_both_causes(stood: bool) -> None:
    action = (0.015, 0.0)
    with reasoner() as r:
        answer = r.counterfactual(
            TOWER, action=action, stood=stood, samples=6000, seed=11, grid=(5, 5)
        )
    q = Quadrature()
    factual = q.stood(action[0])
    evidence = factual if stood else ~factual
    posterior = q.given(evidence)
    assert answer.supported and answer.samples == 6000
    p_evidence = float(np.sum(q.density * evidence))
    within(answer.p_evidence, p_evidence, p_evidence, answer.samples)
    # equal prior weights: the ESS is the number of agreeing draws
    assert answer.ess == pytest.approx(answer.agreeing)
    assert answer.action is not None
    assert answer.action.p_stable == pytest.approx(1.0 if stood else 0.0, abs=1e-12)
    for cell in answer.candidates:
        exact = float(np.sum(posterior * q.stood(cell.x)))
        within(cell.p_stable, exact, exact, answer.ess)
    assert answer.causes is not None
    actuation = float(np.sum(posterior * q.stood(action[0], w=np.zeros_like(q.w))))
    perception = float(np.sum(posterior * q.stood(q.s)))
    within(answer.causes.actuation, actuation, actuation, answer.ess)
    within(answer.causes.perception, perception, perception, answer.ess)
    assert answer.baseline is not None
    exact_baseline = float(np.sum(posterior * q.stood(Z_X)))
    within(answer.baseline.p_stable, exact_baseline, exact_baseline, answer.ess)
    mean = float(np.sum(posterior * q.s))
    sd = math.sqrt(float(np.sum(posterior * (q.s - mean) ** 2)))
    (block,) = answer.posterior
    assert abs(block.mean[0] - mean) <= 4 * sd / math.sqrt(answer.ess)
    assert block.sigma[0] == pytest.approx(sd, rel=4 / math.sqrt(2 * answer.ess))
    # a fall teaches that the block sits further to -x than seen; y learns nothing
    if not stood:
        assert mean < Z_X - 0.001
    assert block.sigma[1] == pytest.approx(SIGMA_Z, rel=0.1)


def _predictive_z2(agree_rate: float, n_draws: int, reps: int, seed: int) -> np.ndarray:
    """z² of a fresh S from the exact posterior against the reported N(mean, σ²).

    The evidence is independent of S here, so the exact posterior is the proposal's
    N(0, 1); a posterior with fewer than 10 agreeing draws is not reported (min_ess).
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(reps):
        agrees = rng.random(n_draws) < agree_rate
        if agrees.sum() < 10:
            continue
        weights = agrees / agrees.sum()
        found = Posterior(weights, float(agrees.sum()), agree_rate, int(agrees.sum()))
        (block,) = posterior_positions(found, rng.normal(size=(n_draws, 1, 2)))
        fresh = rng.normal(size=2)
        out.extend(((fresh - np.array(block.mean)) / np.array(block.sigma)) ** 2)
    return np.array(out)


def test_the_posterior_sigma_covers_the_monte_carlo_error_of_few_draws() -> None:
    # sent back as a prior, the posterior is taken as exact: from ~15 effective draws a
    # plug-in σ made a fresh true S look 1.3 σ² away on average (overconfident)
    z2 = _predictive_z2(agree_rate=0.1, n_draws=150, reps=4000, seed=0)
    assert len(z2) > 6000
    assert float(np.mean(z2)) == pytest.approx(1.0, abs=0.07)


def test_the_achieved_position_weighs_the_draws_by_its_gaussian_likelihood() -> None:
    action, seen_x, seen_sigma = (0.015, 0.0), 0.03, 0.004
    with reasoner() as r:
        answer = r.counterfactual(
            TOWER,
            action=action,
            stood=False,
            achieved={"position": [seen_x, 0.0, 0.08], "sigma": [seen_sigma, 0.5, 0.5]},
            samples=8000,
            seed=5,
            grid=(1, 3),
        )
    q = Quadrature()
    likelihood = np.exp(-0.5 * ((action[0] + q.w - seen_x) / seen_sigma) ** 2)
    posterior = q.given(~q.stood(action[0]), likelihood)
    assert answer.ess < answer.agreeing  # the likelihood makes the weights unequal
    assert answer.causes is not None
    actuation = float(np.sum(posterior * q.stood(action[0], w=np.zeros_like(q.w))))
    within(answer.causes.actuation, actuation, actuation, answer.ess)
    for cell in answer.candidates:
        exact = float(np.sum(posterior * q.stood(cell.x)))
        within(cell.p_stable, exact, exact, answer.ess)


def test_evidence_the_model_thought_impossible_is_answered_as_such() -> None:
    # the toy stands wherever the block lands: a fall agrees with no draw
    with reasoner(cut=10.0, counterfactual_max_samples=800) as r:
        answer = r.counterfactual(TOWER, action=(0.0, 0.0), stood=False, samples=50, seed=2)
    assert not answer.supported
    assert answer.ess == 0.0 and answer.agreeing == 0 and answer.p_evidence == 0.0
    assert answer.samples == 800 and answer.samples_requested == 50
    assert answer.candidates == () and answer.causes is None and answer.posterior == ()
    assert "effective sample size of 0.0" in (answer.reason or "")
    body = answer.to_dict()
    assert body["supported"] is False and "causes" not in body and body["candidates"] == []


def test_the_server_draws_more_samples_until_enough_agree() -> None:
    # a fall at the centre needs D >= 2 cm: P ~ 8 %, about 4 of 50 draws
    with reasoner(counterfactual_min_ess=40.0) as r:
        answer = r.counterfactual(TOWER, action=(Z_X, 0.0), stood=False, samples=50, seed=3)
    assert answer.supported
    assert answer.samples > 50 and answer.samples_requested == 50
    assert answer.ess >= 40.0
    assert all(c.samples == answer.samples for c in answer.candidates)


def test_moved_blocks_are_evidence_checked_against_the_simulators_per_block_verdicts() -> None:
    with reasoner() as r:
        placed_fell = r.counterfactual(
            TOWER, action=(0.015, 0.0), stood=False, moved=[1], samples=400, seed=4
        )
        fell = r.counterfactual(TOWER, action=(0.015, 0.0), stood=False, samples=400, seed=4)
        bottom_moved = r.counterfactual(
            TOWER, action=(0.015, 0.0), stood=False, moved=[0, 1], samples=400, seed=4
        )
    # the toy only ever moves the placed block: "it fell off" is the same evidence as
    # "it fell", and "the bottom block moved too" agrees with no draw
    assert placed_fell.to_dict()["candidates"] == fell.to_dict()["candidates"]
    assert placed_fell.ess == fell.ess > 0
    assert not bottom_moved.supported and bottom_moved.agreeing == 0


def test_same_seed_same_answer_and_draws_shared_with_next_best_action() -> None:
    with reasoner() as r:
        first = r.counterfactual(TOWER, action=(0.015, 0.0), stood=False, samples=300, seed=9)
        second = r.counterfactual(TOWER, action=(0.015, 0.0), stood=False, samples=300, seed=9)
    a, b = first.to_dict(), second.to_dict()
    a.pop("elapsed_ms"), b.pop("elapsed_ms")
    assert a == b


BODY = {"tower": TOWER.to_dict(), "action": {"x": 0.01, "y": 0.0}, "outcome": {"stood": False}}


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"action": {"x": 0.05, "y": 0.0}}, "action", "off the top face"),
        ({"action": {"x": 0.0}}, "action.y", "required"),
        ({"action": None}, "action", "required"),
        ({"outcome": {"stood": False, "moved": [2]}}, "outcome.moved[0]", "from 0 to 1"),
        ({"outcome": {"stood": False, "moved": [-1]}}, "outcome.moved[0]", "from 0 to 1"),
        ({"outcome": {"stood": False, "moved": [1, 1]}}, "outcome.moved[1]", "twice"),
        ({"outcome": {"stood": True, "moved": [1]}}, "outcome.moved", "stood"),
        ({"outcome": {"stood": False, "moved": []}}, "outcome.moved", "fell"),
        ({"outcome": {"moved": [1]}}, "outcome.stood", "required"),
        ({"outcome": {"stood": "no"}}, "outcome.stood", "boolean"),
        (
            {"achieved": {"position": [0.0, 0.0, 0.1], "sigma": [0.01, 0.0, 0.01]}},
            "achieved.sigma[1]",
            "positive",
        ),
        ({"achieved": {"position": [0.0, 0.0, 0.1], "sigma": -1.0}}, "achieved.sigma", "positive"),
        ({"achieved": {"position": [0.0, 0.0]}}, "achieved.sigma", "required"),
        ({"adaptive": True}, "adaptive", "not available"),
        ({"tau_stable": 0.5}, "tau_stable", "unknown"),
    ],
)
def test_bad_evidence_names_the_field(change: dict[str, object], field: str, words: str) -> None:
    with pytest.raises(InvalidInput) as caught:
        counterfactual_query({**BODY, **change})
    assert caught.value.field == field
    assert words in caught.value.message
