"""The causal Bayesian network of one time step, written in Pyro (SPEC §2).

Nodes, in causal order, and their Pyro sites::

    S_{k-1}  "true_state"        latent true block positions (N, B, 3); prior p(S)
    Z_{k-1}  "observation"       z = S + W_Z, observed (obs=z): W_Z ~ N(mu_Z, sigma_Z)
    A_k      "action"            the robot's policy given z (default: centre of the
                                 perceived top block); a query overrides it with
                                 pyro.poutine.do(data={"action": a})
    W_A      "actuation_noise"   N(mu_A, sigma_A) per sample, shared by every
                                 candidate (common random numbers)
    S_k      transition          PyBullet simulation of S plus the new block
                                 released at a + W_A
    IsStable "is_stable"         deterministic verdict of the simulated end state
             "route"             how each verdict was reached (physics.SCREEN,
                                 EARLY_STOP, FULL; UNDECIDED in another share)

All sample sites live in a ``pyro.plate("samples", N)``; the action lives in a
``pyro.plate("candidates", C)`` so one trace evaluates every candidate of a
next-best-action query against the same latent states and the same actuation
noise. The observation noise W_Z enters as the likelihood of the observed site
(z given S fixes W_Z = z - S).

Several looks z_1..z_K of one tower (SPEC §7) are observed in a ``pyro.plate("looks",
K)``: each look carries its own, independent W_Z from the same noise model.

The proposal (``guide``) is the exact posterior of each coordinate under the
Gaussian parts of the model: from the looks alone, N(mean_k(z_k) - mu_Z, sigma_Z /
sqrt(K)) (the precision-weighted mean: every look has the same precision); for a
coordinate with a Gaussian prior, the conjugate product of that prior and the looks.
So the importance weights stay equal (ESS = N) however many looks there are and
however tight a prior is; with one look and a flat prior it is q(S | z) = N(z -
mu_Z, sigma_Z), the paper's proposal. It samples the actuation noise and the
policy's action from the model's own distributions, so those factors cancel in the
importance weights. Its sites are drawn in a fixed order, latent state first and
candidate-dependent sites last, so the same seed gives the same latent states and
actuation noise whatever the number of candidates: a query split across workers by
candidates reproduces the single-process numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import pyro
import pyro.distributions as dist
import torch
from pyro.distributions import constraints
from pyro.distributions.torch_distribution import TorchDistribution

from cobra_ppm.core.geometry import placement_batch, stability_batch, target_centres
from cobra_ppm.core.physics import RolloutBatch, RolloutResult
from cobra_ppm.core.scene import horizontal_tolerance, scene_groups
from cobra_ppm.core.types import Noise, PhysicsConfig, PlacedBlock, PositionPrior, Tower

Policy = Callable[[torch.Tensor], torch.Tensor]


# ---------------------------------------------------------------------------
# priors over the latent true state


class Prior:
    """A prior p(S) over true block positions (B, 3). The default is flat."""

    def distribution(self, n_blocks: int) -> TorchDistribution:
        return dist.ImproperUniform(constraints.real, (), (n_blocks, 3))

    def gaussian(self, n_blocks: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None:
        """(loc, scale, known) (B, 3) of the coordinates that have a Gaussian prior, or None.

        The guide uses it to propose those coordinates from the conjugate posterior.
        """
        return None


class FlatPrior(Prior):
    """p(S) ∝ 1: importance weights are all equal under the observation-centred proposal."""


class GaussianPositionPrior(Prior):
    """Known position of some blocks: N(mean, sigma) on the chosen blocks' coordinates.

    ``mean`` and ``sigma`` map a block index to 3-vectors (x, y, z) or 2-vectors
    (x, y; the height stays flat, as the wire's ``prior`` has it); other blocks stay
    flat. For example a table-mounted fixture whose bottom block position is known.
    """

    def __init__(
        self,
        mean: dict[int, Sequence[float]],
        sigma: dict[int, Sequence[float]],
    ) -> None:
        if set(mean) != set(sigma):
            raise ValueError("mean and sigma must name the same blocks")
        if any(len(mean[i]) != len(sigma[i]) or len(mean[i]) not in (2, 3) for i in mean):
            raise ValueError("each block's mean and sigma must both be (x, y) or (x, y, z)")
        self.mean = mean
        self.sigma = sigma

    @classmethod
    def horizontal(cls, priors: Sequence[PositionPrior]) -> GaussianPositionPrior:
        """The prior of a request's ``prior`` entries (x, y per block)."""
        return cls({p.block: p.mean for p in priors}, {p.block: p.sigma for p in priors})

    def gaussian(self, n_blocks: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        loc = torch.zeros(n_blocks, 3, dtype=torch.float64)
        scale = torch.ones(n_blocks, 3, dtype=torch.float64)
        mask = torch.zeros(n_blocks, 3, dtype=torch.bool)
        for index, m in self.mean.items():
            axes = len(m)
            loc[index, :axes] = torch.tensor(m, dtype=torch.float64)
            scale[index, :axes] = torch.tensor(self.sigma[index], dtype=torch.float64)
            mask[index, :axes] = True
        return loc, scale, mask

    def distribution(self, n_blocks: int) -> TorchDistribution:
        return _PartlyGaussian(*self.gaussian(n_blocks))


class _PartlyGaussian(TorchDistribution):
    """Gaussian on the masked coordinates, flat (log density 0) on the others."""

    arg_constraints: ClassVar[dict[str, constraints.Constraint]] = {}
    support = constraints.real

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, mask: torch.Tensor) -> None:
        self.loc, self.scale, self.known = loc, scale, mask
        super().__init__(torch.Size(), loc.shape, validate_args=False)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        lp = dist.Normal(self.loc, self.scale).log_prob(value)
        return torch.where(self.known, lp, torch.zeros_like(lp)).sum((-1, -2))

    def sample(self, sample_shape: Any = None) -> torch.Tensor:
        raise NotImplementedError("a partly flat prior cannot be sampled; use the guide")


# ---------------------------------------------------------------------------
# the model


def centre_policy(observation: torch.Tensor) -> torch.Tensor:
    """The naive policy on a column: the (x, y) centre of the perceived top block."""
    return observation[-1, :2]


def target_policy(tower: Tower) -> Policy:
    """The naive policy on a scene: the centre of the perceived target's face (SPEC §9);
    on a column, :func:`centre_policy`."""
    target = tower.target or (len(tower) - 1,)
    if len(target) == 1:
        index = target[0]
        return lambda observation: observation[index, :2]

    def face_centre(observation: torch.Tensor) -> torch.Tensor:
        centre = target_centres(tower, observation.detach().cpu().numpy())
        return torch.as_tensor(centre, dtype=observation.dtype)

    return face_centre


@dataclass
class TowerModel:
    """The CBN of SPEC §2 for one perceived tower. Callables ``model`` and ``guide``.

    ``model(n_samples)`` answers the stability query (no placement);
    ``model(n_samples, n_candidates)`` adds the action, the actuation noise and the
    placement of ``placed``. ``transition`` hands start states to ``simulate``, the
    engine with everything the query's rollouts need bound to it (where shortcuts
    apply, the share of the work, the cancel check: the Reasoner's business, not the
    model's); the verdicts and their routes come back as the trace's deterministic
    sites. ``physics`` places the block (its sizes and the table).
    """

    observed: Tower
    noise: Noise
    simulate: Callable[[RolloutBatch], RolloutResult]
    prior: Prior
    placed: PlacedBlock | None = None
    # None: the centre of the perceived target (the top block of a column)
    policy: Policy | None = None
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    # every look z_1..z_K of the tower; empty: the one look ``observed``
    looks: tuple[Tower, ...] = ()

    def __post_init__(self) -> None:
        if self.policy is None:
            self.policy = centre_policy if self.observed.is_column else target_policy(self.observed)
        self.z = torch.tensor([b.position for b in self.observed.blocks], dtype=torch.float64)
        self.z_looks = torch.tensor(
            [[b.position for b in look.blocks] for look in self.looks or (self.observed,)],
            dtype=torch.float64,
        )  # (K, B, 3)
        self.mu_z = torch.tensor(self.noise.observation_mean, dtype=torch.float64)
        self.sigma_z = torch.tensor(self.noise.observation_sigma, dtype=torch.float64)
        self.mu_a = torch.tensor(self.noise.action_mean, dtype=torch.float64)
        self.sigma_a = torch.tensor(self.noise.action_sigma, dtype=torch.float64)
        # a scene's separate groups of blocks, screened each on its own (the fast path)
        looks = len(self.looks) or 1
        contact = 4.0 / 3.0 * horizontal_tolerance(self.noise, looks)
        self.groups = scene_groups(self.observed, contact, physics=self.physics)
        self.placed_groups = (
            None
            if self.placed is None
            else scene_groups(self.observed, contact, placed=True, physics=self.physics)
        )

    @property
    def n_blocks(self) -> int:
        return len(self.observed)

    def _policy_distribution(self) -> TorchDistribution:
        assert self.policy is not None
        return dist.Delta(self.policy(self.z), event_dim=1)

    def _actuation_distribution(self) -> TorchDistribution:
        return dist.Normal(self.mu_a, self.sigma_a).to_event(1)

    def model(self, n_samples: int, n_candidates: int | None = None) -> torch.Tensor:
        with pyro.plate("samples", n_samples, dim=-1):
            state = pyro.sample("true_state", self.prior.distribution(self.n_blocks))
            with pyro.plate("looks", self.z_looks.shape[0], dim=-2):
                pyro.sample(
                    "observation",
                    dist.Normal(state + self.mu_z, self.sigma_z).to_event(2),
                    obs=self.z_looks.unsqueeze(-3),  # (K, 1, B, 3) against samples (N,)
                )
            if n_candidates is not None:
                actuation = pyro.sample("actuation_noise", self._actuation_distribution())
        if n_candidates is None:
            stable, route = self.transition(state)
        else:
            with pyro.plate("candidates", n_candidates, dim=-2):
                # under poutine.do this returns the intervened value
                action = pyro.sample("action", self._policy_distribution())
                # what the transition receives: the intervention under do(), else the policy
                pyro.deterministic("applied_action", action, event_dim=1)
            stable, route = self.transition(state, action, actuation)
        pyro.deterministic("route", route)
        return pyro.deterministic("is_stable", stable)

    def guide(self, n_samples: int, n_candidates: int | None = None) -> None:
        with pyro.plate("samples", n_samples, dim=-1):
            pyro.sample("true_state", self.proposal())
            if n_candidates is not None:
                pyro.sample("actuation_noise", self._actuation_distribution())
        if n_candidates is not None:
            with pyro.plate("candidates", n_candidates, dim=-2):
                pyro.sample("action", self._policy_distribution())

    def proposal(self) -> TorchDistribution:
        """q(S | z_1..z_K): the exact posterior of each coordinate's Gaussian factors."""
        looks = self.z_looks.shape[0]
        loc = (self.z_looks - self.mu_z).mean(0)  # (B, 3); one look: z - mu_Z exactly
        scale = (self.sigma_z / math.sqrt(looks)).expand_as(loc)
        gaussian = self.prior.gaussian(self.n_blocks)
        if gaussian is not None:
            prior_loc, prior_scale, known = gaussian
            look_precision = looks / self.sigma_z**2
            prior_precision = 1.0 / prior_scale**2
            variance = 1.0 / (look_precision + prior_precision)
            conjugate = variance * (look_precision * loc + prior_precision * prior_loc)
            loc = torch.where(known, conjugate, loc)
            scale = torch.where(known, variance.sqrt(), scale)
        return dist.Normal(loc, scale).to_event(2)

    # -- the transition function S_{k-1}, A, W_A -> IsStable(S_k) ---------------

    def transition(
        self,
        state: torch.Tensor,
        action: torch.Tensor | None = None,
        actuation: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """IsStable of every start state, and the route that decided it (same shape)."""
        positions = state.detach().cpu().numpy()
        if action is None:
            result = self.simulate(stability_batch(positions, self.observed, self.groups))
            return (
                torch.as_tensor(result.stable, dtype=torch.float64),
                torch.as_tensor(result.routes, dtype=torch.float64),
            )
        assert actuation is not None
        batch = self.placement_states(positions, action, actuation)
        n_cand, n_samp = batch.count // positions.shape[0], positions.shape[0]
        result = self.simulate(batch)
        shape = (n_cand, n_samp)
        return (
            torch.as_tensor(result.stable.reshape(shape), dtype=torch.float64),
            torch.as_tensor(result.routes.reshape(shape), dtype=torch.float64),
        )

    def placement_states(
        self, positions: np.ndarray, action: torch.Tensor, actuation: torch.Tensor
    ) -> RolloutBatch:
        """The start states (C x N, candidate-major) of placing the block at ``action``.

        ``positions`` (N, B, 3) are the sampled true states; ``action`` holds one (x, y)
        per candidate, (C, 1, 2) (the same for every sample, as ``do(A = a)`` gives it)
        or one per candidate and sample, (C, N, 2) (an action that depends on the
        sampled state, e.g. aimed at the true top block); ``actuation`` (N, 3) is W_A.
        """
        assert self.placed is not None
        n_samp = positions.shape[0]
        raw = action.detach().cpu().numpy()
        actions = raw.reshape(-1, 1, 2) if raw.ndim < 3 else raw.reshape(-1, raw.shape[-2], 2)
        actions = np.broadcast_to(actions, (actions.shape[0], n_samp, 2))  # (C, N, 2)
        noise = actuation.detach().cpu().numpy()  # (N, 3)
        n_cand = actions.shape[0]
        applied = np.empty((n_cand, n_samp, 3))
        applied[..., :2] = actions + noise[None, :, :2]
        applied[..., 2] = noise[None, :, 2]
        tower_positions = np.broadcast_to(positions, (n_cand, *positions.shape)).reshape(
            n_cand * n_samp, *positions.shape[1:]
        )
        return placement_batch(
            tower_positions,
            self.observed,
            self.placed,
            applied.reshape(n_cand * n_samp, 3),
            self.physics,
            self.placed_groups,
        )
