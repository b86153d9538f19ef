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

from dataclasses import replace

import numpy as np

from cobra_ppm.core.envelope import Envelope, GeneralRule, Lengths, Scale, ScreenThresholds
from cobra_ppm.core.geometry import footprint_corners, footprint_depth, rotation_matrices
from cobra_ppm.core.physics import (
    REFERENCE,
    SCREEN,
    SKIPPED,
    RolloutBatch,
    RolloutOptions,
    RolloutResult,
    Simulator,
)
from cobra_ppm.core.support import contact_margins, substacks

__all__ = ["ScreenThresholds", "ScreenedSimulator", "contact_margins", "screen_applies"]


def screen_applies(batch: RolloutBatch, thresholds: ScreenThresholds) -> np.ndarray:
    """Which start states the static argument covers (M,): flat blocks, enough friction."""
    up = rotation_matrices(batch.orientations)[..., 2, 2]  # cos of each block's tilt
    flat = np.all(up >= np.cos(np.radians(thresholds.max_tilt_deg)), axis=1)
    grippy = bool(np.all(batch.frictions >= thresholds.min_friction))
    return flat & grippy


def general_verdicts(
    batch: RolloutBatch,
    per_contact: np.ndarray,
    drop: np.ndarray,
    rule: GeneralRule,
) -> tuple[np.ndarray, np.ndarray]:
    """The general rule's static verdicts (M,) each: (stands, falls).

    Falls: a sub-stack's centre of mass outside its support polygon (static
    equilibrium; the calibrated released-block rules decided 2 of 178 wrongly on the
    robot's scenes, so they stay with the calibrated world). Stands:
    at every contact k the margin is at least ``stable_margin`` + ``height_margin`` ×
    h_k + √(2 η h_k · drop · m / M_k) — the margin a released block of mass m falling
    ``drop`` onto the sub-stack of mass M_k and centre-of-mass height h_k could tip if a
    share η of its energy went into raising that sub-stack over its support's edge
    (M g h (√(1 + (d/h)²) − 1) ≈ M g d² / 2h); and no sub-stack more than
    ``max_load_ratio`` times heavier than the block under it.
    """
    margins = per_contact.min(axis=1)
    dropped = drop > 1e-9
    released = np.where(dropped, batch.masses[-1], 0.0)
    heights, totals = substacks(batch)
    energy = 2 * rule.impact * heights * (drop * released)[:, None] / totals[None, :]
    needed = rule.stable_margin + rule.height_margin * heights + np.sqrt(energy)
    lowest = float(np.min(batch.sizes))
    stands = np.all(per_contact >= needed, axis=1) & (drop <= rule.max_drop_edges * lowest)
    if np.any(totals[1:] > rule.max_load_ratio * batch.masses[:-1]):
        stands[:] = False  # a load the contact below gives way under: simulate
    falls = margins < 0.0
    return stands & ~falls, falls


def static_verdicts(
    batch: RolloutBatch, envelope: Envelope, gravity: float
) -> tuple[np.ndarray, np.ndarray]:
    """The screen's verdicts (M,) each on a column's start states: (sure stable, sure
    unstable); neither: the start state needs simulating."""
    t = envelope.screen_thresholds.scaled(Scale.of_batch(batch, gravity))
    per_contact = contact_margins(batch)
    margins = per_contact.min(axis=1)
    static = screen_applies(batch, t)  # flat blocks, enough friction
    lift = batch.positions[..., 2] - batch.rest_positions[..., 2]  # (M, B)
    drop = lift.max(axis=1)
    dropped = drop > 1e-9
    # the at-rest rules were measured on towers at rest, the others on placements
    in_domain = np.where(
        dropped, envelope.where("released", batch), envelope.where("screen", batch)
    )
    applies = static & in_domain
    needed = np.where(dropped, t.stable_margin_drop, t.stable_margin)
    # the top block is the released one, and its own contact is the narrowest
    top = dropped & (lift[:, -1] == drop) & (np.argmin(per_contact, axis=1) == batch.n_blocks - 1)
    sure_stable = applies & (
        (margins >= needed) | (top & (margins >= t.top_stable_margin) & (drop < t.top_stable_drop))
    )
    sure_unstable = applies & (
        (margins < -t.unstable_margin)
        | ((drop >= t.fall_drop) & (margins < t.fall_margin_drop))
        | (top & (margins < t.top_fall_margin))
    )
    general = static & ~in_domain & envelope.where("general", batch)
    if general.any():
        rule = envelope.general_rule.scaled(Lengths.of_batch(batch), gravity)
        stands, falls = general_verdicts(batch, per_contact, drop, rule)
        sure_stable |= general & stands
        sure_unstable |= general & falls
    return sure_stable, sure_unstable


CONTACT_SLACK = 0.001  # m: groups this close in a draw may touch


def group_verdicts(
    batch: RolloutBatch, envelope: Envelope, gravity: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The screen on a scene of separate groups of blocks (``RolloutBatch.groups``):
    (stands (M,), falls (M,), solo (M,) int).

    Stands: every group is a column the screen finds standing at rest, or with the
    placed block settling on it; nothing moves, so groups that do not touch cannot
    interact. Falls: a column the screen finds falling, far enough from every other
    group that it cannot be caught before the verdict's thresholds (``isolated``).
    ``solo``: where one column far enough from the rest (``alone``) is undecided and every
    other group stands, its index (its own rollout decides the sample: the others stay
    where they are, out of its reach); else -1. Anything else is left to the simulation of the
    whole scene, as is a draw that brings two groups into contact.
    """
    assert batch.groups is not None
    n = batch.count
    corners = footprint_corners(batch.positions, batch.sizes, batch.orientations)
    touching = np.zeros(n, dtype=bool)
    for a, first in enumerate(batch.groups):
        for second in batch.groups[a + 1 :]:
            for i in first.blocks:
                for j in second.blocks:
                    depth = footprint_depth(corners[:, i], corners[:, j])
                    touching |= depth > -CONTACT_SLACK
    stable = np.zeros((len(batch.groups), n), dtype=bool)
    unstable = np.zeros((len(batch.groups), n), dtype=bool)
    for k, group in enumerate(batch.groups):
        if group.column:
            stable[k], unstable[k] = static_verdicts(batch.blocks(group.blocks), envelope, gravity)
    isolated = np.array([g.column and g.isolated for g in batch.groups])
    alone = np.array([g.column and g.alone for g in batch.groups])
    stands = stable.all(axis=0) & ~touching
    falls = (unstable & isolated[:, None]).any(axis=0) & ~touching
    undecided = ~(stable | unstable)
    one = undecided.sum(axis=0) == 1
    which = np.argmax(undecided, axis=0)
    solo = np.where(one & alone[which] & ~touching & ~falls, which, -1)
    return stands, falls, solo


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
        solo = np.full(batch.count, -1)
        if not batch.column and batch.groups:
            # a scene of separate columns: each screened on its own
            sure_stable, sure_unstable, solo = group_verdicts(batch, envelope, self.config.gravity)
        else:
            sure_stable, sure_unstable = static_verdicts(batch, envelope, self.config.gravity)
        undecided = ~(sure_stable | sure_unstable)
        route = np.full(batch.count, SCREEN, dtype=np.int8)
        if options.triage is not None and undecided.any():
            simulate = undecided & np.asarray(options.triage(sure_stable, undecided), dtype=bool)
            route[undecided & ~simulate] = SKIPPED
            undecided = simulate
        stable = sure_stable.copy()
        displacement = np.where(sure_stable, 0.0, np.inf)
        tilt = np.zeros(batch.count)
        steps = np.zeros(batch.count, dtype=np.int64)
        # the samples one group decides alone, group by group (that column's own rollout,
        # with its shortcuts), then the rest as the whole scene; one deal over all calls
        calls = [(undecided & (solo == k), k) for k in range(len(batch.groups or ()))]
        calls.append((undecided & (solo < 0), -1))
        dealt = 0
        for mask, group in calls:
            chosen = np.flatnonzero(mask)
            if not chosen.size:
                continue
            part = batch.subset(chosen)
            if group >= 0:
                assert batch.groups is not None
                part = part.blocks(batch.groups[group].blocks)
            simulated = self.inner.rollout(part, replace(options, deal_offset=dealt))
            dealt += chosen.size
            stable[chosen] = simulated.stable
            displacement[chosen] = simulated.displacement
            tilt[chosen] = simulated.tilt_deg
            steps[chosen] = simulated.steps
            route[chosen] = simulated.routes
        return RolloutResult(stable, displacement, tilt, steps, route)
