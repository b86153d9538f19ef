"""Typed answers of the two queries; ``to_dict`` gives the wire JSON of SPEC §6."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cobra_ppm.core.physics import Routes
from cobra_ppm.core.scene import Scene
from cobra_ppm.core.types import PositionPrior


def _scene_fields(out: dict[str, Any], scene: Scene | None, target: bool = True) -> None:
    """The scene's ``support`` (and ``target``) in the request's block order (SPEC §9)."""
    if scene is None:
        return
    out["support"] = scene.support()
    if target:
        out["target"] = scene.target_wire()


@dataclass(frozen=True)
class SampleDetail:
    """One importance sample: the sampled true positions, its weight and verdict."""

    positions: tuple[tuple[float, float, float], ...]
    weight: float
    stable: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "positions": [list(p) for p in self.positions],
            "weight": self.weight,
            "stable": self.stable,
        }


@dataclass(frozen=True)
class StabilityResult:
    p_stable: float
    stable: bool
    threshold: float
    samples: int
    ess: float
    interval: tuple[float, float]
    seed: int
    elapsed_ms: float = 0.0
    samples_detail: tuple[SampleDetail, ...] | None = None
    routes: Routes = field(default_factory=Routes)
    scene: Scene | None = None

    @property
    def rollouts(self) -> int:
        return self.routes.total

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "p_stable": self.p_stable,
            "stable": self.stable,
            "threshold": self.threshold,
            "samples": self.samples,
            "ess": self.ess,
            "interval": list(self.interval),
            "seed": self.seed,
            "elapsed_ms": self.elapsed_ms,
            "routes": self.routes.to_dict(),
        }
        if self.samples_detail is not None:
            out["samples_detail"] = [d.to_dict() for d in self.samples_detail]
        _scene_fields(out, self.scene, target=False)
        return out


@dataclass(frozen=True)
class ScoredAction:
    """A placement (x, y) in the world frame, m, and its success probability.

    ``samples``: the samples a grid candidate's Φ rests on (all N unless adaptive).
    ``unsimulated`` (adaptive answers): how many of them the screen left undecided and
    the decision did not need simulated; Φ counts them as half, so the Φ of every
    verdict they could have had lies within ± unsimulated / (2 samples).
    """

    x: float
    y: float
    p_stable: float
    samples: int | None = None
    unsimulated: int | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"x": self.x, "y": self.y, "p_stable": self.p_stable}
        if self.samples is not None:
            out["samples"] = self.samples
        if self.unsimulated is not None:
            out["unsimulated"] = self.unsimulated
        return out


@dataclass(frozen=True)
class NextBestActionResult:
    action: ScoredAction
    feasible: bool
    best: ScoredAction
    baseline: ScoredAction
    candidates: tuple[ScoredAction, ...]
    stable_set: tuple[int, ...]
    samples: int
    seed: int
    elapsed_ms: float = 0.0
    ess: float = 0.0
    routes: Routes = field(default_factory=Routes)
    chosen_by: str = "centroid"  # or "best": see reasoner.assemble
    confidence: float | None = None  # adaptive answers: the confidence of the stopping tests
    scene: Scene | None = None

    @property
    def rollouts(self) -> int:
        return self.routes.total

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "action": self.action.to_dict(),
            "feasible": self.feasible,
            "best": self.best.to_dict(),
            "baseline": self.baseline.to_dict(),
            "candidates": [c.to_dict() for c in self.candidates],
            "stable_set": list(self.stable_set),
            "samples": self.samples,
            "seed": self.seed,
            "elapsed_ms": self.elapsed_ms,
            "routes": self.routes.to_dict(),
            "chosen_by": self.chosen_by,
        }
        if self.confidence is not None:
            out["confidence"] = self.confidence
        _scene_fields(out, self.scene)
        return out


@dataclass(frozen=True)
class Causes:
    """P(would have stood | evidence) in the two cause worlds of SPEC §8."""

    actuation: float  # the same draws, W_A = 0
    perception: float  # aimed at the true top-block centre, the same W_A

    def to_dict(self) -> dict[str, float]:
        return {"actuation": self.actuation, "perception": self.perception}


@dataclass(frozen=True)
class CounterfactualResult:
    """The answer of ``POST /v1/counterfactual`` (SPEC §8).

    ``supported`` false: too few draws agreed with the evidence (ESS below the floor
    even at the most samples the server draws); ``reason`` says so with the figures,
    and there are no counterfactual values (``candidates`` empty, no causes).
    ``samples``: the draws the answer rests on (the server may draw more than the
    ``samples_requested`` to find agreeing ones).
    """

    supported: bool
    reason: str | None
    candidates: tuple[ScoredAction, ...]
    action: ScoredAction | None  # the commanded action under the evidence
    baseline: ScoredAction | None
    causes: Causes | None
    posterior: tuple[PositionPrior, ...]
    p_evidence: float
    p_evidence_interval: tuple[float, float]
    ess: float
    agreeing: int
    samples: int
    samples_requested: int
    seed: int
    elapsed_ms: float = 0.0
    routes: Routes = field(default_factory=Routes)
    scene: Scene | None = None

    @property
    def rollouts(self) -> int:
        return self.routes.total

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "supported": self.supported,
            "candidates": [c.to_dict() for c in self.candidates],
            "posterior": [p.to_dict() for p in self.posterior],
            "p_evidence": self.p_evidence,
            "p_evidence_interval": list(self.p_evidence_interval),
            "ess": self.ess,
            "agreeing": self.agreeing,
            "samples": self.samples,
            "samples_requested": self.samples_requested,
            "seed": self.seed,
            "elapsed_ms": self.elapsed_ms,
            "routes": self.routes.to_dict(),
        }
        if self.reason is not None:
            out["reason"] = self.reason
        if self.action is not None:
            out["action"] = self.action.to_dict()
        if self.baseline is not None:
            out["baseline"] = self.baseline.to_dict()
        if self.causes is not None:
            out["causes"] = self.causes.to_dict()
        _scene_fields(out, self.scene)
        return out
