"""The physics seam: a batch of start states in, end states and stability verdicts out.

The Pyro model calls a :class:`Simulator` as its transition function. Anything with
a ``rollout(batch) -> RolloutResult`` method will do: the PyBullet engine of the
model (``pybullet_engine.py``), the static-equilibrium screen that wraps it
(``screen.py``), the MuJoCo ground truth of the evaluation, or a toy simulator in
the tests whose answer is known in closed form.

The verdict is SPEC §2's ``IsStable``: after the horizon every block has moved less
than ``move_threshold`` from its reference pose and its up axis has tilted less
than ``tilt_threshold_deg``. The reference pose of a block is its start pose, except
for a block released above its support (the placed block): its reference is where
it would rest, so the release drop itself is not counted as movement.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cobra_ppm.core.types import PhysicsConfig


@dataclass(frozen=True)
class RolloutBatch:
    """M start states of the same blocks (same sizes, masses, frictions), poses varying.

    Shapes: ``sizes`` (B, 3) full edge lengths; ``masses``, ``frictions`` (B,);
    ``positions`` (M, B, 3) start centres; ``orientations`` (M, B, 4) quaternions
    (x, y, z, w); ``rest_positions`` (M, B, 3) reference centres for the movement
    verdict (equal to ``positions`` except for released blocks).
    """

    sizes: np.ndarray
    masses: np.ndarray
    frictions: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    rest_positions: np.ndarray

    def __post_init__(self) -> None:
        m, b = self.positions.shape[:2]
        assert self.sizes.shape == (b, 3), self.sizes.shape
        assert self.masses.shape == (b,) and self.frictions.shape == (b,)
        assert self.orientations.shape == (m, b, 4), self.orientations.shape
        assert self.rest_positions.shape == (m, b, 3)

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_blocks(self) -> int:
        return int(self.positions.shape[1])

    def subset(self, index: np.ndarray) -> RolloutBatch:
        return RolloutBatch(
            self.sizes,
            self.masses,
            self.frictions,
            self.positions[index],
            self.orientations[index],
            self.rest_positions[index],
        )


@dataclass(frozen=True)
class RolloutResult:
    """Per start state: the verdict, and what it was decided on."""

    stable: np.ndarray  # (M,) bool
    displacement: np.ndarray  # (M,) largest block displacement from its reference, m
    tilt_deg: np.ndarray  # (M,) largest tilt of a block's up axis, degrees
    steps: np.ndarray  # (M,) physics steps simulated (0 = decided without simulating)
    # (M,) bool: which verdicts this simulator decided; None = all. A simulator asked for
    # one share of the work (see :class:`Share`) leaves the other shares undecided.
    decided: np.ndarray | None = None

    @staticmethod
    def empty() -> RolloutResult:
        return RolloutResult(
            np.zeros(0, dtype=bool), np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64)
        )

    @staticmethod
    def concat(parts: list[RolloutResult], order: np.ndarray | None = None) -> RolloutResult:
        if not parts:
            return RolloutResult.empty()
        stable = np.concatenate([p.stable for p in parts])
        disp = np.concatenate([p.displacement for p in parts])
        tilt = np.concatenate([p.tilt_deg for p in parts])
        steps = np.concatenate([p.steps for p in parts])
        decided = np.concatenate([p.decided_mask for p in parts])
        if order is not None:
            out = np.empty_like(order)
            out[order] = np.arange(len(order))
            stable, disp, tilt, steps = stable[out], disp[out], tilt[out], steps[out]
            decided = decided[out]
        return RolloutResult(stable, disp, tilt, steps, None if decided.all() else decided)

    @property
    def decided_mask(self) -> np.ndarray:
        return np.ones(len(self.stable), dtype=bool) if self.decided is None else self.decided


def simulator_chain(simulator: object) -> list[object]:
    """``simulator`` and every simulator it wraps (through ``.inner``), outermost first."""
    chain = []
    while simulator is not None:
        chain.append(simulator)
        simulator = getattr(simulator, "inner", None)
    return chain


class Share(Protocol):
    """Which of the start states handed to a physics engine it simulates itself.

    Workers that run the same query (same seed, so the same draws and the same
    start states in the same order) each with one share of a deal together decide
    every sample exactly once, so the merged answer equals the unsplit one.
    """

    @property
    def lead(self) -> bool:
        """The share that also counts the verdicts a screen decided (once per deal)."""
        ...

    def indices(self, count: int) -> Iterator[int]:
        """The positions, among ``count`` start states, this share simulates."""
        ...


@dataclass(frozen=True)
class StaticShare:
    """Every ``parts``-th start state from ``part``: a fixed deal."""

    part: int = 0
    parts: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.part < self.parts:
            raise ValueError(f"share {self.part} of {self.parts}")

    @property
    def lead(self) -> bool:
        return self.part == 0

    def indices(self, count: int) -> Iterator[int]:
        return iter(range(self.part, count, self.parts))


WHOLE = StaticShare()


def set_share(simulator: object, share: Share) -> None:
    """Give the physics engine behind ``simulator`` its share of the work.

    The engine then simulates only the start states the share deals it and marks
    the others undecided; a screen in front decides its clear-cut states in every
    share. :data:`WHOLE` restores the undivided engine.
    """
    taken = False
    for engine in simulator_chain(simulator):
        if hasattr(engine, "share"):
            engine.share = share
            taken = True
    if not taken and share != WHOLE:
        raise TypeError(f"{type(simulator).__name__} cannot simulate a share of the work")


class Simulator(Protocol):
    """The transition function of the causal model."""

    config: PhysicsConfig

    def rollout(self, batch: RolloutBatch) -> RolloutResult:
        """Simulate every start state of ``batch`` for the horizon; return the verdicts."""
        ...


def up_axes(quaternions: np.ndarray) -> np.ndarray:
    """The body z axis in world coordinates for quaternions (..., 4) in (x, y, z, w)."""
    x, y, z, w = (quaternions[..., i] for i in range(4))
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def tilt_degrees(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Angle between the up axes of two orientation arrays (..., 4), degrees."""
    cos = np.clip(np.sum(up_axes(start) * up_axes(end), axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def verdict(
    config: PhysicsConfig,
    rest_positions: np.ndarray,
    start_orientations: np.ndarray,
    end_positions: np.ndarray,
    end_orientations: np.ndarray,
) -> tuple[bool, float, float]:
    """IsStable of one end state (arrays (B, 3) and (B, 4)): (stable, displacement, tilt)."""
    displacement = float(np.max(np.linalg.norm(end_positions - rest_positions, axis=-1)))
    tilt = float(np.max(tilt_degrees(start_orientations, end_orientations)))
    stable = displacement < config.move_threshold and tilt < config.tilt_threshold_deg
    return stable, displacement, tilt
