"""Importance sampling against closed-form posteriors, with a toy transition."""

from __future__ import annotations

import math
from typing import Any

import pytest

from cobra_ppm.core.model import GaussianPositionPrior, Prior
from cobra_ppm.core.queries import Defaults
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Limits, Noise, Tower

from .toys import FirstKSimulator, ThresholdSimulator

SIGMA = 0.01  # observation sigma, m
Z_X = 0.004  # observed x of the bottom block
CUT = 0.0  # the toy says "stable" iff the true x > CUT
N = 20_000
BIG = Defaults(limits=Limits(max_samples=N))


def phi(x: float) -> float:
    return 0.5 * (1 + math.erf(x / math.sqrt(2)))


def tower() -> Tower:
    return Tower((Block((Z_X, 0.0, 0.0375)),))


def noise(mean_x: float = 0.0) -> Noise:
    return Noise((SIGMA,) * 3, (mean_x, 0.0, 0.0), (0.0157,) * 3, (0.0, 0.0, 0.0))


def binomial_tolerance(p: float, n_eff: float) -> float:
    return 4 * math.sqrt(max(p * (1 - p), 1e-4) / n_eff)  # 4 standard errors


def test_flat_prior_matches_closed_form_posterior_and_weights_are_equal():
    reasoner = Reasoner(defaults=BIG, simulator=ThresholdSimulator(CUT))
    result = reasoner.stability(tower(), samples=N, seed=11, noise=noise())
    exact = phi((Z_X - CUT) / SIGMA)  # posterior of x is N(z, sigma^2)
    assert result.ess == pytest.approx(N, rel=1e-9)  # flat prior: equal weights
    assert abs(result.p_stable - exact) < binomial_tolerance(exact, N)
    assert result.interval[0] < exact < result.interval[1]


def test_p_stable_at_the_threshold_as_a_fraction_is_stable_whatever_the_rounding():
    # 6 of 12 equal weights sum to 0.49999999999999994: still p = 0.5 = the threshold
    with Reasoner(simulator=FirstKSimulator(6)) as reasoner:
        result = reasoner.stability(tower(), samples=12, seed=1, threshold=0.5)
    assert result.p_stable == pytest.approx(0.5, abs=1e-15)
    assert result.stable


def test_observation_mean_shifts_the_posterior():
    bias = 0.006  # the sensor reads 6 mm too far in +x
    reasoner = Reasoner(defaults=BIG, simulator=ThresholdSimulator(CUT))
    result = reasoner.stability(tower(), samples=N, seed=12, noise=noise(bias))
    exact = phi((Z_X - bias - CUT) / SIGMA)
    assert abs(result.p_stable - exact) < binomial_tolerance(exact, N)


def test_gaussian_prior_is_proposed_from_the_conjugate_posterior_so_weights_stay_equal():
    prior_mean, prior_sigma = -0.01, 0.008
    prior = GaussianPositionPrior({0: (prior_mean, 0.0, 0.0375)}, {0: (prior_sigma, 1.0, 1.0)})
    reasoner = Reasoner(defaults=BIG, simulator=ThresholdSimulator(CUT), prior=prior)
    result = reasoner.stability(tower(), samples=N, seed=13, noise=noise())
    precision = 1 / SIGMA**2 + 1 / prior_sigma**2
    post_mean = (Z_X / SIGMA**2 + prior_mean / prior_sigma**2) / precision
    exact = phi((post_mean - CUT) * math.sqrt(precision))
    flat = phi((Z_X - CUT) / SIGMA)
    assert result.ess == pytest.approx(N, rel=1e-9)  # conjugate proposal: equal weights
    assert abs(result.p_stable - exact) < binomial_tolerance(exact, result.ess)
    assert abs(result.p_stable - flat) > 0.2  # and it is not the flat answer


class OpaqueGaussianPrior(Prior):
    """The same Gaussian density, but not declared Gaussian: the guide stays
    observation-centred and the importance weights must do the re-weighting."""

    def __init__(self, inner: GaussianPositionPrior) -> None:
        self.inner = inner

    def distribution(self, n_blocks: int) -> Any:
        return self.inner.distribution(n_blocks)


def test_a_prior_the_guide_does_not_know_reweights_samples_to_the_posterior():
    prior_mean, prior_sigma = -0.01, 0.008
    inner = GaussianPositionPrior({0: (prior_mean, 0.0, 0.0375)}, {0: (prior_sigma, 1.0, 1.0)})
    reasoner = Reasoner(
        defaults=BIG, simulator=ThresholdSimulator(CUT), prior=OpaqueGaussianPrior(inner)
    )
    result = reasoner.stability(tower(), samples=N, seed=13, noise=noise())
    precision = 1 / SIGMA**2 + 1 / prior_sigma**2
    post_mean = (Z_X / SIGMA**2 + prior_mean / prior_sigma**2) / precision
    exact = phi((post_mean - CUT) * math.sqrt(precision))
    assert result.ess < 0.9 * N  # the prior really re-weighted the samples
    assert abs(result.p_stable - exact) < binomial_tolerance(exact, result.ess)
