"""Realistic randomised requests for the load tests (shared by the locustfile and the bench).

A robot perceiving a hand-stacked tower sees 2 to 4 blocks, each offset from the
one below by about a centimetre and turned a few degrees, with masses that
differ a little; the towers here are drawn that way, so that load tests exercise
the physics as real traffic would (some towers fall, most stand). Every request
gets a random seed. Block centres sit exactly one block height above the block
below (the server re-seats them anyway).

Sizes are settings (environment variables, so the locustfile can be tuned from
the command line too):

    COBRA_LOAD_SAMPLES       importance samples per stability query   (default 20)
    COBRA_LOAD_NBA_SAMPLES   importance samples per next-best-action  (default 10)
    COBRA_LOAD_GRID          next-best-action grid, e.g. 3x3          (default 3x3)
    COBRA_LOAD_MAX_BLOCKS    tallest tower drawn                      (default 4)
"""

from __future__ import annotations

import math
import os
import random
from dataclasses import dataclass
from typing import Any

CUBE = 0.075


@dataclass(frozen=True)
class LoadShape:
    """How big each generated query is."""

    stability_samples: int = 20
    nba_samples: int = 10
    grid: tuple[int, int] = (3, 3)
    min_blocks: int = 2
    max_blocks: int = 4

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> LoadShape:
        env = dict(os.environ if env is None else env)
        grid_text = env.get("COBRA_LOAD_GRID", "3x3").lower().replace(",", "x")
        rows, _, cols = grid_text.partition("x")
        return cls(
            stability_samples=int(env.get("COBRA_LOAD_SAMPLES", "20")),
            nba_samples=int(env.get("COBRA_LOAD_NBA_SAMPLES", "10")),
            grid=(int(rows), int(cols or rows)),
            max_blocks=int(env.get("COBRA_LOAD_MAX_BLOCKS", "4")),
        )


def random_tower(rng: random.Random, *, min_blocks: int = 2, max_blocks: int = 4) -> dict[str, Any]:
    """A perceived tower as the wire ``Tower`` JSON: bottom first, small random offsets."""
    count = rng.randint(min_blocks, max_blocks)
    x = y = yaw = 0.0
    blocks = []
    for level in range(count):
        if level:
            x += rng.gauss(0.0, 0.012)
            y += rng.gauss(0.0, 0.012)
            yaw += rng.gauss(0.0, math.radians(6.0))
        half = yaw / 2.0
        blocks.append(
            {
                "id": f"b{level}",
                "position": [round(x, 5), round(y, 5), round(CUBE * (level + 0.5), 5)],
                "orientation": [0.0, 0.0, round(math.sin(half), 6), round(math.cos(half), 6)],
                "mass": round(rng.uniform(0.08, 0.14), 4),
            }
        )
    return {"blocks": blocks}


def random_seed(rng: random.Random) -> int:
    return rng.randrange(0, 2**63)


def stability_body(rng: random.Random, shape: LoadShape) -> dict[str, Any]:
    """A ``POST /v1/stability`` body."""
    return {
        "tower": random_tower(rng, min_blocks=shape.min_blocks, max_blocks=shape.max_blocks),
        "samples": shape.stability_samples,
        "seed": random_seed(rng),
    }


def next_best_action_body(rng: random.Random, shape: LoadShape) -> dict[str, Any]:
    """A ``POST /v1/next-best-action`` body (towers one block shorter: the next one is placed)."""
    return {
        "tower": random_tower(
            rng, min_blocks=max(1, shape.min_blocks - 1), max_blocks=shape.max_blocks - 1
        ),
        "grid": list(shape.grid),
        "samples": shape.nba_samples,
        "seed": random_seed(rng),
    }
