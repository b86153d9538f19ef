"""do(A = a) is a real Pyro intervention on the action site."""

from __future__ import annotations

import numpy as np
import pyro.poutine as poutine
import pytest
import torch

from cobra_ppm.core.inference import seeded
from cobra_ppm.core.model import FlatPrior, TowerModel
from cobra_ppm.core.types import Block, Noise, PlacedBlock, Tower

from .toys import PlacementWindowSimulator

TOWER = Tower((Block((0.0, 0.0, 0.0375)), Block((0.01, -0.02, 0.1125))))


def model_and_simulator() -> tuple[TowerModel, PlacementWindowSimulator]:
    simulator = PlacementWindowSimulator(0.03)
    model = TowerModel(
        TOWER, Noise(), simulator.rollout, FlatPrior(), PlacedBlock(), physics=simulator.config
    )
    return model, simulator


def test_without_do_the_action_comes_from_the_policy():
    model, simulator = model_and_simulator()
    with seeded(0):
        guide = poutine.trace(model.guide).get_trace(8, 1)
        trace = poutine.trace(poutine.replay(model.model, trace=guide)).get_trace(8, 1)
    action = trace.nodes["action"]["value"]
    assert torch.allclose(action.reshape(2), torch.tensor([0.01, -0.02], dtype=torch.float64))
    assert torch.equal(trace.nodes["applied_action"]["value"], action)
    applied = simulator.batches[-1].positions[:, -1, :2]
    noise = trace.nodes["actuation_noise"]["value"][:, :2].numpy()
    np.testing.assert_allclose(applied, np.array([0.01, -0.02]) + noise)


def test_with_do_the_action_comes_from_the_intervention():
    model, simulator = model_and_simulator()
    chosen = torch.tensor([[[0.025, 0.005]], [[-0.02, 0.0]]], dtype=torch.float64)
    with seeded(0):
        guide = poutine.trace(model.guide).get_trace(8, 2)
        do_model = poutine.do(model.model, data={"action": chosen})
        trace = poutine.trace(poutine.replay(do_model, trace=guide)).get_trace(8, 2)
    applied_action = trace.nodes["applied_action"]["value"]
    assert torch.equal(applied_action, chosen)  # downstream sees the intervention
    # the trace's "action" site still holds the policy's sample: do() split the node
    assert torch.allclose(
        trace.nodes["action"]["value"][0, 0], torch.tensor([0.01, -0.02], dtype=torch.float64)
    )
    applied = simulator.batches[-1].positions[:, -1, :2].reshape(2, 8, 2)
    noise = trace.nodes["actuation_noise"]["value"][:, :2].numpy()
    np.testing.assert_allclose(applied[0], np.array([0.025, 0.005]) + noise)
    np.testing.assert_allclose(applied[1], np.array([-0.02, 0.0]) + noise)
    # common random numbers: both candidates saw the same latent states
    bottoms = simulator.batches[-1].positions[:, 0, :2].reshape(2, 8, 2)
    np.testing.assert_array_equal(bottoms[0], bottoms[1])


def test_intervention_gives_the_closed_form_success_probability():
    from math import erf, sqrt

    from cobra_ppm.core.queries import Defaults
    from cobra_ppm.core.reasoner import Reasoner
    from cobra_ppm.core.types import Limits

    from .toys import PlacementBoxSimulator

    n = 40_000
    big = Defaults(limits=Limits(max_samples=n))
    half_width, sigma_z, sigma_a = 0.03, 0.012, 0.0157
    reasoner = Reasoner(defaults=big, simulator=PlacementBoxSimulator(half_width))
    noise = {"observation_sigma": sigma_z, "action_sigma": sigma_a}
    query = reasoner.action_query(TOWER, samples=n, seed=5, noise=noise)
    # on the top block's centre (0.01, -0.02), 2 cm off in x, and 2 cm off in y
    targets = np.array([[0.01, -0.02], [0.03, -0.02], [0.01, 0.0]])
    p, ess, _ = reasoner.candidate_probabilities(query, targets)

    def cdf(v: float) -> float:
        return 0.5 * (1 + erf(v / sqrt(2)))

    def window(mu: float, sd: float) -> float:
        return cdf((half_width - mu) / sd) - cdf((-half_width - mu) / sd)

    def closed_form(target: np.ndarray, sd: float) -> float:
        # per axis: offset = (a - top_true) + w_a, top_true ~ N(top_seen, sigma_z)
        return window(target[0] - 0.01, sd) * window(target[1] + 0.02, sd)

    sd = sqrt(sigma_z**2 + sigma_a**2)
    assert ess == pytest.approx(n)
    for target, estimate in zip(targets, p, strict=True):
        expected = closed_form(target, sd)
        tolerance = 4 * sqrt(expected * (1 - expected) / n)  # 4 standard errors
        assert estimate == pytest.approx(expected, abs=tolerance)
        # a model that dropped the observation noise would be caught
        assert abs(closed_form(target, sigma_a) - expected) > 2 * tolerance
