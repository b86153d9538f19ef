"""The RViz pictures of a decision and of a scene's supports, as plain marker descriptions.

Everything is drawn in the table frame, where the service reasons. A decision
(:func:`decision_markers`):

- ``tower``: the perceived blocks (grey, translucent; the placement target blue);
- ``candidates``: one flat tile per grid cell on the target's face, coloured by Φ from red
  (0) through yellow (0.5) to green (1); cells of the stable set are opaque;
- ``phi``: Φ of each cell as text above its tile;
- ``chosen``: the placed block at the chosen pose, and ``chosen_label`` its Φ and
  whether the choice is feasible;
- ``baseline``: a blue sphere at the centre of the target's face (the naive policy).

The supports of a scene (:func:`support_markers`), ``support``: for every block a
LINE_LIST from its centre down to the centre of each block it rests on (orange), or
straight down to the table (grey) when it stands there.

The node turns each :class:`MarkerSpec` into a ``visualization_msgs/Marker`` (the
``kind`` numbers are that message's type constants) after a DELETEALL marker, so a
new answer replaces the old picture.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Sequence, Tuple

from cobra_ppm_ros.frames import Quat, Vec3, yaw_rotation
from cobra_ppm_ros.wire import DEFAULT_BLOCK_SIZE, Body, Seat, Support, grid_shape

CUBE, SPHERE, LINE_LIST, TEXT_VIEW_FACING = 1, 2, 5, 9  # visualization_msgs/Marker types
Colour = Tuple[float, float, float, float]
TILE_THICKNESS = 0.002  # m
TILE_FILL = 0.9  # a tile covers this fraction of its cell, so the grid lines show
TEXT_HEIGHT = 0.008  # m
LINE_WIDTH = 0.003  # m
BLOCK_GREY: Colour = (0.6, 0.6, 0.65, 0.5)
TARGET_BLUE: Colour = (0.35, 0.55, 0.95, 0.6)
ON_A_BLOCK: Colour = (1.0, 0.55, 0.1, 1.0)
ON_THE_TABLE: Colour = (0.55, 0.55, 0.55, 1.0)


class MarkerSpec(NamedTuple):
    ns: str
    id: int
    kind: int
    position: Vec3
    orientation: Quat
    scale: Vec3
    colour: Colour
    text: str = ""
    points: tuple[Vec3, ...] = ()  # LINE_LIST: pairs of end points, in the marker's frame


def phi_colour(p_stable: float, alpha: float = 1.0) -> Colour:
    """Red at Φ = 0, yellow at 0.5, green at 1."""
    p = min(max(float(p_stable), 0.0), 1.0)
    if p < 0.5:
        return (1.0, 2.0 * p, 0.0, alpha)
    return (2.0 * (1.0 - p), 1.0, 0.0, alpha)


def decision_markers(tower: Body, answer: Any, where: Seat) -> list[MarkerSpec]:
    """Markers of one answer: ``tower`` the wire tower and ``where`` its seat (table frame)."""
    specs: list[MarkerSpec] = []
    for i, block in enumerate(tower["blocks"]):
        specs.append(
            MarkerSpec(
                "tower",
                i,
                CUBE,
                _vec(block["position"]),
                _quat(block.get("orientation", (0.0, 0.0, 0.0, 1.0))),
                _vec(block.get("size", DEFAULT_BLOCK_SIZE)),
                TARGET_BLUE if i in where.target else BLOCK_GREY,
            )
        )
    length, width = grid_shape(answer, where)
    tile = (
        where.top_size[0] / length * TILE_FILL,
        where.top_size[1] / width * TILE_FILL,
        TILE_THICKNESS,
    )
    tile_z = where.top_face_z + TILE_THICKNESS / 2.0
    heading = yaw_rotation(where.top_yaw)
    stable = set(answer.stable_set)
    for i, candidate in enumerate(answer.candidates):
        centre = (candidate.x, candidate.y, tile_z)
        alpha = 1.0 if i in stable else 0.6
        specs.append(
            MarkerSpec(
                "candidates", i, CUBE, centre, heading, tile, phi_colour(candidate.p_stable, alpha)
            )
        )
        specs.append(
            MarkerSpec(
                "phi",
                i,
                TEXT_VIEW_FACING,
                (candidate.x, candidate.y, tile_z + TEXT_HEIGHT),
                (0.0, 0.0, 0.0, 1.0),
                (0.0, 0.0, TEXT_HEIGHT),
                (1.0, 1.0, 1.0, 1.0),
                f"{candidate.p_stable:.2f}",
            )
        )
    action = answer.action
    specs.append(
        MarkerSpec(
            "chosen",
            0,
            CUBE,
            (action.x, action.y, where.rest_z),
            where.placed_orientation,
            where.placed_size,
            phi_colour(action.p_stable, 0.5),
        )
    )
    verdict = "feasible" if answer.feasible else "infeasible (best cell)"
    specs.append(
        MarkerSpec(
            "chosen_label",
            0,
            TEXT_VIEW_FACING,
            (action.x, action.y, where.rest_z + where.placed_size[2] / 2.0 + 2 * TEXT_HEIGHT),
            (0.0, 0.0, 0.0, 1.0),
            (0.0, 0.0, 1.5 * TEXT_HEIGHT),
            (1.0, 1.0, 1.0, 1.0),
            f"Φ {action.p_stable:.2f} {verdict}",
        )
    )
    baseline = answer.baseline
    specs.append(
        MarkerSpec(
            "baseline",
            0,
            SPHERE,
            (baseline.x, baseline.y, where.top_face_z + 0.004),
            (0.0, 0.0, 0.0, 1.0),
            (0.008, 0.008, 0.008),
            (0.1, 0.3, 1.0, 1.0),
        )
    )
    return specs


def support_markers(tower: Body, support: Sequence[Support]) -> list[MarkerSpec]:
    """One LINE_LIST per block of the wire ``tower`` (table frame): from its centre to the
    centre of each block it rests on, or straight down to the table."""
    blocks = tower["blocks"]
    specs: list[MarkerSpec] = []
    for entry in support:
        centre = _vec(blocks[entry.block]["position"])
        if entry.rests_on:
            ends = [_vec(blocks[j]["position"]) for j in entry.rests_on]
            colour = ON_A_BLOCK
        else:
            ends = [(centre[0], centre[1], 0.0)]
            colour = ON_THE_TABLE
        points = tuple(p for end in ends for p in (centre, end))
        specs.append(
            MarkerSpec(
                "support",
                entry.block,
                LINE_LIST,
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0, 1.0),
                (LINE_WIDTH, 0.0, 0.0),
                colour,
                points=points,
            )
        )
    return specs


def _vec(values: Sequence[float]) -> Vec3:
    return (float(values[0]), float(values[1]), float(values[2]))


def _quat(values: Sequence[float]) -> Quat:
    return (float(values[0]), float(values[1]), float(values[2]), float(values[3]))
