"""The two queries as validated values, parsed from wire dictionaries (SPEC §6).

REST, gRPC and the Python API all build a :class:`StabilityQuery` or an
:class:`ActionQuery` through these functions, so they validate the same way and
name offending fields the same way (``samples``, ``tower.blocks[2].mass``, ...).

A query holds its perceived tower as ``observations``, the looks (one for a request
that sends ``tower``, 1 to 32 for one that sends ``observations``), and ``tower``,
their fusion (:func:`cobra_ppm.core.types.fuse_looks`: the look itself when there
is one), which places the candidate grid and the baseline. ``prior`` lists the
blocks whose horizontal position the robot knows.
"""

from __future__ import annotations

import math
import secrets
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from cobra_ppm.core.geometry import target_face, yaw_of
from cobra_ppm.core.scene import (
    ReadScene,
    Scene,
    block_reference,
    column_scene,
    parse_target,
    read_scene,
)
from cobra_ppm.core.types import (
    DEFAULT_LIMITS,
    MAX_OBSERVATIONS,
    Block,
    Limits,
    Noise,
    PlacedBlock,
    PositionPrior,
    Tower,
    Vec3,
    check_mass_ratio,
    finite_number,
    reject_unknown,
    sigma3,
    vec3,
)
from cobra_ppm.errors import InvalidInput

MAX_SEED = 2**63
Mode = Literal["fast", "reference"]
MODES: tuple[str, ...] = ("fast", "reference")


@dataclass(frozen=True)
class Defaults:
    """What an omitted request field means. Settings override these."""

    noise: Noise = field(default_factory=Noise)
    samples: int = 50
    threshold: float = 0.5
    grid: tuple[int, int] = (5, 5)
    tau_stable: float = 0.8
    tau_cluster: float = 0.2
    limits: Limits = DEFAULT_LIMITS
    # adaptive next-best action: confidence of the stopping tests, indifference margin
    adaptive_confidence: float = 0.95
    adaptive_margin: float = 0.0
    # counterfactuals: the ESS below which the evidence's posterior is too thin to answer
    # on, and the most samples the server draws looking for agreeing ones
    counterfactual_min_ess: float = 10.0
    counterfactual_max_samples: int = 1000

    def as_dict(self) -> dict[str, Any]:
        return {
            "noise": self.noise.to_dict(),
            "samples": self.samples,
            "threshold": self.threshold,
            "grid": list(self.grid),
            "tau_stable": self.tau_stable,
            "tau_cluster": self.tau_cluster,
            "adaptive": {
                "confidence": self.adaptive_confidence,
                "margin": self.adaptive_margin,
            },
            "counterfactual": {
                "min_ess": self.counterfactual_min_ess,
                "max_samples": self.counterfactual_max_samples,
            },
        }


@dataclass(frozen=True)
class StabilityQuery:
    tower: Tower
    noise: Noise
    samples: int
    seed: int
    threshold: float
    return_samples: bool = False
    mode: Mode | None = None  # None: the reasoner's own (the server's setting)
    observations: tuple[Tower, ...] = ()
    prior: tuple[PositionPrior, ...] = ()
    # the request's scene (supports, canonical order; SPEC §9); None: a hand-built column
    scene: Scene | None = None

    @property
    def looks(self) -> tuple[Tower, ...]:
        """Every perceived tower the model observes (``(tower,)`` when built by hand)."""
        return self.observations or (self.tower,)


@dataclass(frozen=True)
class ActionQuery:
    tower: Tower
    block: PlacedBlock
    noise: Noise
    grid: tuple[int, int]
    samples: int
    seed: int
    tau_stable: float
    tau_cluster: float
    mode: Mode | None = None
    observations: tuple[Tower, ...] = ()
    prior: tuple[PositionPrior, ...] = ()
    # sequential allocation over candidates (core/adaptive.py); samples is then the most
    # any candidate gets; confidence and margin of its stopping tests (settings)
    adaptive: bool = False
    adaptive_confidence: float = 0.95
    adaptive_margin: float = 0.0
    scene: Scene | None = None

    @property
    def looks(self) -> tuple[Tower, ...]:
        """Every perceived tower the model observes (``(tower,)`` when built by hand)."""
        return self.observations or (self.tower,)


def check_int(value: Any, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise InvalidInput(name, "must be an integer")
    if not low <= value <= high:
        raise InvalidInput(name, f"must be an integer from {low} to {high}")
    return int(value)


def check_unit(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InvalidInput(name, "must be a finite number")
    if not 0.0 <= float(value) <= 1.0:
        raise InvalidInput(name, "must be in [0, 1]")
    return float(value)


def check_seed(value: Any) -> int:
    if value is None:
        return secrets.randbits(63)
    return check_int(value, "seed", 0, MAX_SEED - 1)


def check_grid(value: Any, limits: Limits) -> tuple[int, int]:
    if isinstance(value, str | bytes) or not isinstance(value, list | tuple) or len(value) != 2:
        raise InvalidInput("grid", "must be [L, W], two integers")
    length = check_int(value[0], "grid[0]", 1, limits.max_grid)
    width = check_int(value[1], "grid[1]", 1, limits.max_grid)
    return (length, width)


def check_mode(value: Any) -> Mode | None:
    if value is None:
        return None
    if value not in MODES:
        raise InvalidInput("mode", f"must be one of {', '.join(repr(m) for m in MODES)}")
    return value


# A query's fields come as wire values (the transports' and the CLI's dicts) or as the
# core's typed values (the Python API's Tower, PlacedBlock, Noise, PositionPrior): a
# typed value is checked as it is (``validated``), never turned into a dict to be parsed.


def _tower(value: Any, name: str, limits: Limits) -> Tower:
    if isinstance(value, Tower):
        return value.validated(name, limits)
    return Tower.from_dict(value, name, limits)


def _placed(value: Any, limits: Limits) -> PlacedBlock:
    if isinstance(value, PlacedBlock):
        return value.validated("block", limits)
    return PlacedBlock.from_dict(value, "block", limits)


def _noise(value: Any, defaults: Defaults) -> Noise:
    if isinstance(value, Noise):
        return value.validated("noise", defaults.limits)
    return Noise.from_dict(value, "noise", defaults.limits, defaults.noise)


def _prior_entry(value: Any, name: str, n_blocks: int, limits: Limits) -> PositionPrior:
    if isinstance(value, PositionPrior):
        return value.validated(name, n_blocks, limits)
    return PositionPrior.from_dict(value, name, n_blocks, limits)


def _looks(data: Mapping[str, Any], limits: Limits) -> tuple[Tower, ...]:
    """The perceived towers: ``tower`` (one look) or ``observations`` (1 to 32), not both."""
    tower, observations = data.get("tower"), data.get("observations")
    if tower is not None and observations is not None:
        raise InvalidInput("observations", "give either tower or observations, not both")
    if tower is not None:
        return (_tower(tower, "tower", limits),)
    if observations is None:
        raise InvalidInput("tower", "is required (or observations, a list of looks)")
    if isinstance(observations, str | bytes) or not isinstance(observations, list | tuple):
        raise InvalidInput("observations", "must be a list of towers")
    if not 1 <= len(observations) <= MAX_OBSERVATIONS:
        raise InvalidInput(
            "observations", f"must hold 1 to {MAX_OBSERVATIONS} towers, got {len(observations)}"
        )
    looks = tuple(_tower(raw, f"observations[{i}]", limits) for i, raw in enumerate(observations))
    for i, look in enumerate(looks[1:], start=1):
        if len(look) != len(looks[0]):
            raise InvalidInput(
                f"observations[{i}].blocks",
                f"holds {len(look)} blocks; every look must show the same "
                f"{len(looks[0])} blocks as observations[0], in the same order",
            )
    return looks


def _prior(data: Mapping[str, Any], read: ReadScene, limits: Limits) -> tuple[PositionPrior, ...]:
    """The request's ``prior`` (blocks by index or ``id``), in the canonical order."""
    raw = data.get("prior")
    if raw is None:
        return ()
    if isinstance(raw, str | bytes) or not isinstance(raw, list | tuple):
        raise InvalidInput("prior", "must be a list of {block, mean, sigma}")
    n_blocks = len(read.tower)
    entries = []
    for i, item in enumerate(raw):
        if isinstance(item, Mapping) and isinstance(item.get("block"), str):
            index = block_reference(item["block"], f"prior[{i}].block", read.scene.ids)
            item = {**item, "block": index}
        entries.append(item)
    priors = tuple(
        _prior_entry(item, f"prior[{i}]", n_blocks, limits) for i, item in enumerate(entries)
    )
    seen: set[int] = set()
    for i, entry in enumerate(priors):
        if entry.block in seen:
            raise InvalidInput(f"prior[{i}].block", f"block {entry.block} has a prior already")
        seen.add(entry.block)
    return read.prior(priors)


def _scene(
    data: Mapping[str, Any], looks: tuple[Tower, ...], noise: Noise, limits: Limits
) -> ReadScene:
    names = (
        ["tower"]
        if data.get("tower") is not None
        else [f"observations[{k}]" for k in range(len(looks))]
    )
    return read_scene(looks, noise, target=parse_target(data), names=names, limits=limits)


def stability_query(data: Mapping[str, Any], defaults: Defaults = Defaults()) -> StabilityQuery:
    """Parse and validate a ``POST /v1/stability`` body."""
    reject_unknown(
        data,
        {"tower", "observations", "prior", "noise", "samples", "seed", "threshold"}
        | {"return_samples", "mode"},
    )
    limits = defaults.limits
    looks = _looks(data, limits)
    return_samples = data.get("return_samples") or False
    if not isinstance(return_samples, bool):
        raise InvalidInput("return_samples", "must be a boolean")
    samples = data.get("samples")
    threshold = data.get("threshold")
    noise = _noise(data.get("noise"), defaults)
    read = _scene(data, looks, noise, limits)
    return StabilityQuery(
        tower=read.tower,
        noise=noise,
        samples=defaults.samples
        if samples is None
        else check_int(samples, "samples", 1, limits.max_samples),
        seed=check_seed(data.get("seed")),
        threshold=defaults.threshold if threshold is None else check_unit(threshold, "threshold"),
        return_samples=return_samples,
        observations=read.looks,
        prior=_prior(data, read, limits),
        mode=check_mode(data.get("mode")),
        scene=read.scene,
    )


def action_query(data: Mapping[str, Any], defaults: Defaults = Defaults()) -> ActionQuery:
    """Parse and validate a ``POST /v1/next-best-action`` body."""
    reject_unknown(
        data,
        {"tower", "observations", "prior", "block", "noise", "grid", "samples", "seed"}
        | {"tau_stable", "tau_cluster", "mode", "adaptive", "target"},
    )
    adaptive = data.get("adaptive")
    if adaptive is None:
        adaptive = False
    if not isinstance(adaptive, bool):
        raise InvalidInput("adaptive", "must be a boolean")
    limits = defaults.limits
    looks = _looks(data, limits)
    if len(looks[0]) >= limits.max_blocks:
        raise InvalidInput(
            "tower.blocks" if data.get("tower") is not None else "observations[0].blocks",
            f"holds {len(looks[0])} blocks; with the placed block the limit is {limits.max_blocks}",
        )
    noise = _noise(data.get("noise"), defaults)
    read = _scene(data, looks, noise, limits)
    tower = read.tower
    samples = data.get("samples")
    grid = data.get("grid")
    tau_stable = data.get("tau_stable")
    tau_cluster = data.get("tau_cluster")
    block = _placed(data.get("block"), limits)
    for target in tower.targets:
        check_mass_ratio(block.mass, target.mass, "block.mass", limits)
    return ActionQuery(
        tower=tower,
        block=block,
        noise=noise,
        grid=defaults.grid if grid is None else check_grid(grid, limits),
        samples=defaults.samples
        if samples is None
        else check_int(samples, "samples", 1, limits.max_samples),
        seed=check_seed(data.get("seed")),
        tau_stable=defaults.tau_stable
        if tau_stable is None
        else check_unit(tau_stable, "tau_stable"),
        tau_cluster=defaults.tau_cluster
        if tau_cluster is None
        else check_unit(tau_cluster, "tau_cluster"),
        observations=read.looks,
        prior=_prior(data, read, limits),
        mode=check_mode(data.get("mode")),
        adaptive=adaptive,
        adaptive_confidence=defaults.adaptive_confidence,
        adaptive_margin=defaults.adaptive_margin,
        scene=read.scene,
    )


# -- counterfactuals (SPEC §8) --------------------------------------------------------


@dataclass(frozen=True)
class Outcome:
    """What happened after the placement: did the tower stand, and which blocks moved.

    ``moved``: indices of the blocks that moved past the verdict's thresholds, the
    placed block being ``len(tower)``; None when the robot did not say.
    """

    stood: bool
    moved: tuple[int, ...] | None = None


@dataclass(frozen=True)
class Achieved:
    """Where the released block was seen before the outcome, with its own noise."""

    position: Vec3
    sigma: Vec3


@dataclass(frozen=True)
class CounterfactualQuery:
    """Evidence (the looks, the commanded action, the outcome) and the grid to answer on.

    ``base`` carries the perception, the placed block, the noise, the grid, the seed
    and ``samples`` (the draws asked for; the server may draw more, up to
    ``max_samples``, to find ones that agree with the evidence).
    """

    base: ActionQuery
    action: tuple[float, float]
    outcome: Outcome
    achieved: Achieved | None = None
    min_ess: float = 10.0
    max_samples: int = 1000

    @property
    def tower(self) -> Tower:
        return self.base.tower

    @property
    def samples(self) -> int:
        return self.base.samples

    @property
    def seed(self) -> int:
        return self.base.seed

    @property
    def mode(self) -> Mode | None:
        return self.base.mode

    @property
    def grid(self) -> tuple[int, int]:
        return self.base.grid


def _action_on_top(raw: Any, top: Block) -> tuple[float, float]:
    """The commanded (x, y): it must lie on the target's top face (``geometry.target_face``)."""
    if not isinstance(raw, Mapping):
        raise InvalidInput("action", "is required: {x, y}, the commanded placement")
    reject_unknown(raw, ("x", "y"), "action")
    for axis in ("x", "y"):
        if raw.get(axis) is None:
            raise InvalidInput(f"action.{axis}", "is required")
    x, y = finite_number(raw["x"], "action.x"), finite_number(raw["y"], "action.y")
    yaw = yaw_of(np.array(top.orientation))
    dx, dy = x - top.position[0], y - top.position[1]
    u = math.cos(yaw) * dx + math.sin(yaw) * dy
    v = -math.sin(yaw) * dx + math.cos(yaw) * dy
    half_x, half_y = top.size[0] / 2, top.size[1] / 2
    if abs(u) > half_x + 1e-9 or abs(v) > half_y + 1e-9:
        raise InvalidInput(
            "action",
            f"({x:.4f}, {y:.4f}) is off the top face of the placement target "
            f"(centre ({top.position[0]:.4f}, {top.position[1]:.4f}), "
            f"{top.size[0]:.4f} x {top.size[1]:.4f} m)",
        )
    return (x, y)


def _outcome(raw: Any, scene: Scene) -> Outcome:
    """``outcome`` with ``moved`` (request indices or ids; the placed block is
    len(tower)) in the canonical order."""
    n_blocks = len(scene.order)
    canonical = (*scene.canonical_of, n_blocks)
    if not isinstance(raw, Mapping):
        raise InvalidInput("outcome", "is required: {stood, moved?}")
    reject_unknown(raw, ("stood", "moved"), "outcome")
    stood = raw.get("stood")
    if not isinstance(stood, bool):
        raise InvalidInput("outcome.stood", "is required: a boolean")
    moved_raw = raw.get("moved")
    if moved_raw is None:
        return Outcome(stood)
    if isinstance(moved_raw, str | bytes) or not isinstance(moved_raw, list | tuple):
        raise InvalidInput("outcome.moved", "must be a list of block indices")
    moved: list[int] = []
    for i, index in enumerate(moved_raw):
        name = f"outcome.moved[{i}]"
        checked = canonical[block_reference(index, name, scene.ids, extra=1)]
        if checked in moved:
            raise InvalidInput(name, f"block {checked} is listed twice")
        moved.append(checked)
    if stood and moved:
        raise InvalidInput(
            "outcome.moved",
            "a tower that stood has no block past the verdict's thresholds; "
            "give stood: false, or leave moved out",
        )
    if not stood and not moved:
        raise InvalidInput(
            "outcome.moved",
            "a tower that fell has at least one block past the verdict's thresholds; "
            "list them, or leave moved out",
        )
    return Outcome(stood, tuple(sorted(moved)))


def _achieved(raw: Any, limits: Limits) -> Achieved | None:
    if raw is None:
        return None
    if not isinstance(raw, Mapping):
        raise InvalidInput("achieved", "must be {position, sigma}")
    reject_unknown(raw, ("position", "sigma"), "achieved")
    for key in ("position", "sigma"):
        if raw.get(key) is None:
            raise InvalidInput(f"achieved.{key}", "is required")
    position = vec3(raw["position"], "achieved.position")
    for i, value in enumerate(position):
        if abs(value) > limits.max_abs_position:
            raise InvalidInput(
                f"achieved.position[{i}]", f"must be within ±{limits.max_abs_position} m"
            )
    return Achieved(position, sigma3(raw["sigma"], "achieved.sigma", limits))


def counterfactual_query(
    data: Mapping[str, Any], defaults: Defaults = Defaults()
) -> CounterfactualQuery:
    """Parse and validate a ``POST /v1/counterfactual`` body (SPEC §8)."""
    reject_unknown(
        data,
        {"tower", "observations", "prior", "block", "noise", "grid", "samples", "seed"}
        | {"mode", "adaptive", "action", "outcome", "achieved", "target"},
    )
    if data.get("adaptive"):
        raise InvalidInput(
            "adaptive",
            "sequential allocation is not available for counterfactual queries: every "
            "cell is answered on the draws that agree with the evidence (leave it out)",
        )
    base_fields = {
        k: data.get(k) for k in ("tower", "observations", "prior", "block", "noise", "target")
    }
    base = action_query(
        {**base_fields, "grid": data.get("grid"), "samples": data.get("samples")}
        | {"seed": data.get("seed"), "mode": data.get("mode")},
        defaults,
    )
    return CounterfactualQuery(
        base=base,
        action=_action_on_top(data.get("action"), target_face(base.tower)),
        outcome=_outcome(data.get("outcome"), base.scene or column_scene(len(base.tower))),
        achieved=_achieved(data.get("achieved"), defaults.limits),
        min_ess=defaults.counterfactual_min_ess,
        # the server's own limit bounds how far it raises the draws
        max_samples=max(
            base.samples, min(defaults.counterfactual_max_samples, defaults.limits.max_samples)
        ),
    )
