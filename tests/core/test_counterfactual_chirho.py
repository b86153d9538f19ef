"""ChiRho as an independent reference for the counterfactual machinery.

The 1-D linear-Gaussian SCM of ``test_counterfactual.py`` written directly in Pyro and
answered with ChiRho's ``MultiWorldCounterfactual`` and ``do`` (worlds that share the
exogenous draws S and W_A, the factual one conditioned on the fall by keeping the
draws where it fell) must agree with the service's own code path (the Reasoner over a
toy simulator) and with the closed form, each within 4 standard errors.
"""

from __future__ import annotations

import math

import numpy as np
import pyro
import pyro.distributions as dist
import pytest
import torch

from tests.core.test_counterfactual import (
    CUT,
    SIGMA_A,
    SIGMA_Z,
    TOWER,
    Z_X,
    Quadrature,
    reasoner,
)

chirho_handlers = pytest.importorskip("chirho.counterfactual.handlers")
from chirho.indexed.ops import IndexSet, gather  # noqa: E402
from chirho.interventional.handlers import do  # noqa: E402

ACTION = 0.015


def scm(n: int) -> torch.Tensor:
    """S_x | z, W_x, the commanded action, and the verdict D = a + W - S < c."""
    with pyro.plate("draws", n, dim=-1):
        s = pyro.sample("s", dist.Normal(torch.tensor(Z_X), SIGMA_Z))
        w = pyro.sample("w", dist.Normal(torch.tensor(0.0), SIGMA_A))
        a = pyro.sample("a", dist.Delta(torch.tensor(ACTION)))
        return (a + w - s < CUT).double()


def chirho_counterfactuals(
    alternatives: list[float], n: int = 40_000
) -> tuple[list[float], float, int]:
    """P(stood at a' | fell at a) per alternative, and had W_A been 0; and the agreeing draws."""
    pyro.set_rng_seed(0)
    with chirho_handlers.MultiWorldCounterfactual(first_available_dim=-2):
        with do(actions={"a": tuple(torch.tensor(x) for x in alternatives)}):
            stood = scm(n)
        factual = gather(stood, IndexSet(a={0}), event_dim=0).squeeze()
        worlds = [
            gather(stood, IndexSet(a={k + 1}), event_dim=0).squeeze()
            for k in range(len(alternatives))
        ]
    fell = factual == 0
    pyro.set_rng_seed(0)
    with chirho_handlers.MultiWorldCounterfactual(first_available_dim=-2):
        with do(actions={"w": torch.tensor(0.0)}):
            stood_still = scm(n)
        factual_still = gather(stood_still, IndexSet(w={0}), event_dim=0).squeeze()
        still = gather(stood_still, IndexSet(w={1}), event_dim=0).squeeze()
    fell_still = factual_still == 0
    return (
        [float(world[fell].mean()) for world in worlds],
        float(still[fell_still].mean()),
        int(fell.sum()),
    )


def test_chirho_multi_world_agrees_with_the_reasoner_and_the_closed_form() -> None:
    with reasoner() as r:
        ours = r.counterfactual(
            TOWER, action=(ACTION, 0.0), stood=False, samples=6000, seed=11, grid=(5, 1)
        )
    alternatives = [cell.x for cell in ours.candidates]
    theirs, theirs_still, agreeing = chirho_counterfactuals(alternatives)
    q = Quadrature()
    posterior = q.given(~q.stood(ACTION))
    assert ours.causes is not None
    pairs = [
        *(
            (cell.p_stable, chirho, float(np.sum(posterior * q.stood(cell.x))))
            for cell, chirho in zip(ours.candidates, theirs, strict=True)
        ),
        (
            ours.causes.actuation,
            theirs_still,
            float(np.sum(posterior * q.stood(ACTION, w=np.zeros_like(q.w)))),
        ),
    ]
    for mine, chirho, exact in pairs:
        se_mine = math.sqrt(max(exact * (1 - exact), 1e-4) / ours.ess)
        se_chirho = math.sqrt(max(exact * (1 - exact), 1e-4) / agreeing)
        assert abs(chirho - exact) <= 4 * se_chirho, (chirho, exact)
        assert abs(mine - exact) <= 4 * se_mine, (mine, exact)
        assert abs(mine - chirho) <= 4 * math.hypot(se_mine, se_chirho), (mine, chirho)
