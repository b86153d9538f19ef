"""A static-equilibrium screen in front of the physics engine (the fast path).

A single-column tower of flat rigid boxes at rest stands exactly when, at every
contact, the centre of mass of the blocks above lies inside the contact polygon
(the overlap of the two touching faces). The screen computes that margin for
every start state: the signed distance, in metres, from the centre of mass of
each sub-stack to the edge of its support polygon, minimised over the contacts.

* margin >= ``stable_margin`` (``stable_margin_drop`` when a block is released
  above its rest pose): decided stable without simulating;
* margin < -``unstable_margin``: decided unstable without simulating;
* a released block: three rules on its drop and on which contact is the narrowest
  (``ScreenThresholds``);
* otherwise, or outside the screen's domain (``envelope.py``: physics settings,
  blocks, drop, tilt), the start state goes to the wrapped simulator, unless the
  rollout's ``triage`` (adaptive next-best action) says its verdict is not needed.

Static equilibrium is exact physics; the margins are not: PyBullet's contacts let a
tower at rest stand a little outside the ideal polygon and topple a released block a
little inside it. The margins and the released-block rules were calibrated against
the full-horizon reference on 7.5 cm cubes and are applied scaled to each batch's
blocks (``ScreenThresholds.scaled``), inside the envelope's domain, where the scaled
rules were measured too (``docs/calibration.md`` has the recorded tables); outside it
the screen steps aside.
"""

from __future__ import annotations

import numpy as np

from cobra_ppm.core.envelope import Scale, ScreenThresholds
from cobra_ppm.core.geometry import rotation_matrices
from cobra_ppm.core.physics import (
    REFERENCE,
    SCREEN,
    SKIPPED,
    RolloutBatch,
    RolloutOptions,
    RolloutResult,
    Simulator,
)

__all__ = ["ScreenThresholds", "ScreenedSimulator", "contact_margins", "screen_applies"]


def _footprints(positions: np.ndarray, sizes: np.ndarray, orientations: np.ndarray) -> np.ndarray:
    """Corners (M, B, 4, 2) of each block's horizontal footprint (flat blocks)."""
    rot = rotation_matrices(orientations)  # (M, B, 3, 3)
    ex = rot[..., :2, 0] * (sizes[None, :, 0:1] / 2)  # (M, B, 2) half x axis
    ey = rot[..., :2, 1] * (sizes[None, :, 1:2] / 2)
    c = positions[..., :2]
    return np.stack([c - ex - ey, c + ex - ey, c + ex + ey, c - ex + ey], axis=-2)


def _clip(subject: list[np.ndarray], clipper: np.ndarray) -> list[np.ndarray]:
    """Sutherland–Hodgman: the part of polygon ``subject`` inside convex CCW ``clipper``."""
    output = subject
    n = len(clipper)
    for i in range(n):
        a, b = clipper[i], clipper[(i + 1) % n]
        edge = b - a
        inputs, output = output, []
        if not inputs:
            break

        def inside(p: np.ndarray, a: np.ndarray = a, edge: np.ndarray = edge) -> bool:
            return bool(edge[0] * (p[1] - a[1]) - edge[1] * (p[0] - a[0]) >= 0.0)

        prev = inputs[-1]
        for cur in inputs:
            if inside(cur):
                if not inside(prev):
                    output.append(_intersect(prev, cur, a, b))
                output.append(cur)
            elif inside(prev):
                output.append(_intersect(prev, cur, a, b))
            prev = cur
    return output


def _intersect(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    r, s = q - p, b - a
    denom = r[0] * s[1] - r[1] * s[0]
    if abs(denom) < 1e-15:
        return q
    t = ((a[0] - p[0]) * s[1] - (a[1] - p[1]) * s[0]) / denom
    return p + t * r


def _signed_distance(point: np.ndarray, polygon: list[np.ndarray]) -> float:
    """Distance from ``point`` to the boundary of convex CCW ``polygon``; negative outside."""
    if len(polygon) < 3:
        return -np.inf
    n = len(polygon)
    inside = True
    best = np.inf
    for i in range(n):
        a, b = polygon[i], polygon[(i + 1) % n]
        edge = b - a
        length = float(np.hypot(*edge))
        if length < 1e-12:
            continue
        cross = edge[0] * (point[1] - a[1]) - edge[1] * (point[0] - a[0])
        if cross < 0:
            inside = False
        t = np.clip(np.dot(point - a, edge) / (length * length), 0.0, 1.0)
        best = min(best, float(np.hypot(*(point - (a + t * edge)))))
    return best if inside else -best


def _ccw(corners: np.ndarray) -> np.ndarray:
    area = np.sum(
        corners[:, 0] * np.roll(corners[:, 1], -1) - np.roll(corners[:, 0], -1) * corners[:, 1]
    )
    return corners if area > 0 else corners[::-1]


def static_margins(batch: RolloutBatch) -> np.ndarray:
    """Smallest support margin (M,) of every start state, m; from the rest poses."""
    return np.asarray(contact_margins(batch).min(axis=1))


def contact_margins(batch: RolloutBatch) -> np.ndarray:
    """Support margin (M, B) of every contact, m: column k is block k on block k - 1
    (k = 0: on the table), measured for the sub-stack k..top; from the rest poses."""
    pos, orn, masses = batch.rest_positions, batch.orientations, batch.masses
    # centre of mass of each sub-stack k..top, per sample: (M, B, 2)
    weighted = pos[..., :2] * masses[None, :, None]
    totals = np.cumsum(masses[::-1])[::-1]
    above = np.cumsum(weighted[:, ::-1], axis=1)[:, ::-1] / totals[None, :, None]
    rot = rotation_matrices(orn)
    yaw = np.arctan2(rot[..., 1, 0], rot[..., 0, 0])  # (M, B)
    if np.allclose(yaw, yaw[:, :1], atol=1e-9):
        return _margins_common_frame(pos, batch.sizes, yaw[:, 0], above)
    return _margins_general(pos, batch.sizes, orn, above)


def _margins_common_frame(
    pos: np.ndarray, sizes: np.ndarray, yaw: np.ndarray, above: np.ndarray
) -> np.ndarray:
    """Vectorised margins when every block of a sample shares one heading."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]

    def to_frame(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return c * xy[..., 0] + s * xy[..., 1], -s * xy[..., 0] + c * xy[..., 1]

    u, v = to_frame(pos[..., :2])  # block centres in the shared frame, (M, B)
    cu, cv = to_frame(above)
    half_u, half_v = sizes[None, :, 0] / 2, sizes[None, :, 1] / 2
    lo_u, hi_u = u - half_u, u + half_u
    lo_v, hi_v = v - half_v, v + half_v
    # support of block k: its own footprint, cut by the top face of block k-1
    lo_u[:, 1:] = np.maximum(lo_u[:, 1:], (u - half_u)[:, :-1])
    hi_u[:, 1:] = np.minimum(hi_u[:, 1:], (u + half_u)[:, :-1])
    lo_v[:, 1:] = np.maximum(lo_v[:, 1:], (v - half_v)[:, :-1])
    hi_v[:, 1:] = np.minimum(hi_v[:, 1:], (v + half_v)[:, :-1])
    inside = np.minimum.reduce([cu - lo_u, hi_u - cu, cv - lo_v, hi_v - cv])
    du = np.maximum.reduce([lo_u - cu, np.zeros_like(cu), cu - hi_u])
    dv = np.maximum.reduce([lo_v - cv, np.zeros_like(cv), cv - hi_v])
    margin = np.where(inside >= 0, inside, -np.hypot(du, dv))
    margin = np.where((lo_u > hi_u) | (lo_v > hi_v), -np.inf, margin)  # no contact at all
    return np.asarray(margin)


def _margins_general(
    pos: np.ndarray, sizes: np.ndarray, orn: np.ndarray, above: np.ndarray
) -> np.ndarray:
    """Margins with polygon clipping, for blocks of different headings."""
    corners = _footprints(pos, sizes, orn)
    m, b = pos.shape[:2]
    margins = np.empty((m, b))
    for i in range(m):
        for k in range(b):
            foot = _ccw(corners[i, k])
            support = list(foot) if k == 0 else _clip(list(foot), _ccw(corners[i, k - 1]))
            margins[i, k] = _signed_distance(above[i, k], support)
    return margins


def screen_applies(batch: RolloutBatch, thresholds: ScreenThresholds) -> np.ndarray:
    """Which start states the static argument covers (M,): flat blocks, enough friction."""
    up = rotation_matrices(batch.orientations)[..., 2, 2]  # cos of each block's tilt
    flat = np.all(up >= np.cos(np.radians(thresholds.max_tilt_deg)), axis=1)
    grippy = bool(np.all(batch.frictions >= thresholds.min_friction))
    return flat & grippy


class ScreenedSimulator:
    """Decides clear-cut start states statically; simulates only the ambiguous ones.

    The thresholds and where they apply come with every call (``options.envelope``);
    with no envelope (the reference) every start state goes to the wrapped simulator.
    """

    def __init__(self, inner: Simulator) -> None:
        self.inner = inner
        self.config = inner.config

    def close(self) -> None:
        close = getattr(self.inner, "close", None)
        if close is not None:
            close()

    def rollout(self, batch: RolloutBatch, options: RolloutOptions = REFERENCE) -> RolloutResult:
        envelope = options.envelope
        if envelope is None or batch.count == 0:
            return self.inner.rollout(batch, options)
        t = envelope.screen_thresholds.scaled(Scale.of_batch(batch, self.config.gravity))
        per_contact = contact_margins(batch)
        margins = per_contact.min(axis=1)
        applies = screen_applies(batch, t)
        lift = batch.positions[..., 2] - batch.rest_positions[..., 2]  # (M, B)
        drop = lift.max(axis=1)
        dropped = drop > 1e-9
        # the at-rest rules were measured on towers at rest, the others on placements
        in_domain = np.where(
            dropped, envelope.where("released", batch), envelope.where("screen", batch)
        )
        applies &= in_domain
        needed = np.where(dropped, t.stable_margin_drop, t.stable_margin)
        # the top block is the released one, and its own contact is the narrowest
        top = (
            dropped & (lift[:, -1] == drop) & (np.argmin(per_contact, axis=1) == batch.n_blocks - 1)
        )
        sure_stable = applies & (
            (margins >= needed)
            | (top & (margins >= t.top_stable_margin) & (drop < t.top_stable_drop))
        )
        sure_unstable = applies & (
            (margins < -t.unstable_margin)
            | ((drop >= t.fall_drop) & (margins < t.fall_margin_drop))
            | (top & (margins < t.top_fall_margin))
        )
        undecided = ~(sure_stable | sure_unstable)
        route = np.full(batch.count, SCREEN, dtype=np.int8)
        if options.triage is not None and undecided.any():
            simulate = undecided & np.asarray(options.triage(sure_stable, undecided), dtype=bool)
            route[undecided & ~simulate] = SKIPPED
            undecided = simulate
        ambiguous = np.flatnonzero(undecided)
        stable = sure_stable.copy()
        displacement = np.where(sure_stable, 0.0, np.inf)
        tilt = np.zeros(batch.count)
        steps = np.zeros(batch.count, dtype=np.int64)
        if ambiguous.size:
            simulated = self.inner.rollout(batch.subset(ambiguous), options)
            stable[ambiguous] = simulated.stable
            displacement[ambiguous] = simulated.displacement
            tilt[ambiguous] = simulated.tilt_deg
            steps[ambiguous] = simulated.steps
            route[ambiguous] = simulated.routes
        return RolloutResult(stable, displacement, tilt, steps, route)
