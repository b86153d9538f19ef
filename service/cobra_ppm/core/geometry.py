"""Tower geometry: rotations, re-seating sampled states, the placement start state, the grid.

Physical consistency of a sampled true state (SPEC §2): blocks cannot
interpenetrate, so a sampled state keeps its horizontal positions and is re-seated
vertically, each block resting on the one below it and the bottom block on the
table (z = 0). The vertical extent of a rotated box is used, so tilted blocks seat
correctly too. The block to place is released ``release_clearance`` above the
top face of the (sampled) top block; vertical placement noise only adds to that
drop (|w_z| is added), never pushes the block into the one below. Its reference
pose for the movement verdict is where it would rest, so the drop is not counted
as movement.
"""

from __future__ import annotations

import numpy as np

from cobra_ppm.core.physics import RolloutBatch
from cobra_ppm.core.types import Block, PhysicsConfig, PlacedBlock, Tower


def rotation_matrices(quaternions: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in (x, y, z, w) order."""
    x, y, z, w = (quaternions[..., i] for i in range(4))
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def yaw_of(quaternion: np.ndarray) -> float:
    """Heading of a block: angle of its x axis projected onto the table plane, radians."""
    rot = rotation_matrices(np.asarray(quaternion, dtype=float))
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


def vertical_half_extents(sizes: np.ndarray, orientations: np.ndarray) -> np.ndarray:
    """Half the vertical extent of rotated boxes: sizes (B, 3), orientations (..., B, 4)."""
    rot = rotation_matrices(orientations)  # (..., B, 3, 3)
    return 0.5 * np.sum(np.abs(rot[..., 2, :]) * sizes, axis=-1)


def seat_tower(positions: np.ndarray, sizes: np.ndarray, orientations: np.ndarray) -> np.ndarray:
    """Re-seat sampled states: keep x, y; stack z from the table up. Shapes (M, B, 3)."""
    positions = np.array(positions, dtype=float, copy=True)
    half = np.broadcast_to(vertical_half_extents(sizes, orientations), positions.shape[:-1])
    tops = np.cumsum(2.0 * half, axis=-1)
    positions[..., 2] = tops - half
    return positions


def tower_arrays(tower: Tower) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (B, 3), orientations (B, 4), sizes (B, 3), masses (B,), frictions (B,)."""
    blocks = tower.blocks
    return (
        np.array([b.position for b in blocks], dtype=float),
        np.array([b.orientation for b in blocks], dtype=float),
        np.array([b.size for b in blocks], dtype=float),
        np.array([b.mass for b in blocks], dtype=float),
        np.array([b.friction for b in blocks], dtype=float),
    )


def stability_batch(tower_positions: np.ndarray, tower: Tower) -> RolloutBatch:
    """Start states of the stability query: the sampled towers (M, B, 3), re-seated."""
    _, orientations, sizes, masses, frictions = tower_arrays(tower)
    m = tower_positions.shape[0]
    orient = np.broadcast_to(orientations, (m, *orientations.shape)).copy()
    seated = seat_tower(tower_positions, sizes, orient)
    return RolloutBatch(sizes, masses, frictions, seated, orient, seated.copy())


def placement_batch(
    tower_positions: np.ndarray,
    tower: Tower,
    placed: PlacedBlock,
    placement: np.ndarray,
    config: PhysicsConfig,
) -> RolloutBatch:
    """Start states of a placement: sampled towers (M, B, 3) plus the new block.

    ``placement`` (M, 3) holds the applied (x, y) of the new block's centre and the
    vertical placement noise dz; the block is released ``clearance + |dz|`` above
    the sampled top face.
    """
    _, orientations, sizes, masses, frictions = tower_arrays(tower)
    m = tower_positions.shape[0]
    new_orientation = np.array(placed.resolved_orientation(tower), dtype=float)
    orient = np.concatenate(
        [
            np.broadcast_to(orientations, (m, *orientations.shape)),
            np.broadcast_to(new_orientation, (m, 1, 4)),
        ],
        axis=1,
    )
    all_sizes = np.vstack([sizes, np.array(placed.size, dtype=float)[None]])
    xy = np.concatenate([tower_positions[..., :2], placement[:, None, :2]], axis=1)
    rest = seat_tower(
        np.concatenate([xy, np.zeros((m, xy.shape[1], 1))], axis=-1), all_sizes, orient
    )
    start = rest.copy()
    start[:, -1, 2] += config.release_clearance + np.abs(placement[:, 2])
    return RolloutBatch(
        all_sizes,
        np.append(masses, placed.mass),
        np.append(frictions, placed.friction),
        start,
        orient,
        rest,
    )


def candidate_grid(top: Block, grid: tuple[int, int]) -> np.ndarray:
    """Cell centres (L*W, 2) of an L x W grid over the top face, in the block's own frame.

    Row-major: index ``i * W + j`` is cell i along the block's x axis and j along its
    y axis; a yawed block gets a yawed grid.
    """
    length, width = grid
    sx, sy = top.size[0], top.size[1]
    # written so that the middle cell of an odd grid is exactly the block's centre
    # (the centre baseline), which then needs no second evaluation
    u = sx * ((np.arange(length) + 0.5) / length - 0.5)
    v = sy * ((np.arange(width) + 0.5) / width - 0.5)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    yaw = yaw_of(np.array(top.orientation))
    c, s = np.cos(yaw), np.sin(yaw)
    x = top.position[0] + c * uu - s * vv
    y = top.position[1] + s * uu + c * vv
    return np.stack([x.ravel(), y.ravel()], axis=-1)
