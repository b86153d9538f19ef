"""The next-best-action decision rule of SPEC §3 (paper §V-E.2), pure numpy.

Given every candidate's success probability Φ_a:

1. ``A_tau = {a : Φ_a >= tau_stable}``;
2. ``a* = argmax Φ_a`` over ``A_tau``;
3. ``A_stable = {a in A_tau : Φ_a* - Φ_a <= tau_cluster}``;
4. the chosen action is the centroid (mean x, mean y) of ``A_stable``.

If ``A_tau`` is empty the answer is infeasible: the argmax over all candidates
is the fallback action and the stable set is empty.

Φ is a float sum of importance weights, and estimates equal as fractions (24 of 30
samples stable, against τ = 0.8) can differ in their last bits with the order of the
sum (0.7999999999999999): every comparison allows ``TIE``, so the rule decides on the
fractions, not on the rounding. Of candidates tied for the largest Φ (common: with N
equal weights Φ takes N + 1 values) the argmax is the one nearest the grid's centre,
the perceived top block's (the least offset of the placements the model cannot tell
apart), then the first in grid order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TIE = 1e-12  # far below one sample's weight at the largest accepted N (1/1000)


@dataclass(frozen=True)
class Selection:
    feasible: bool
    best_index: int
    stable_set: tuple[int, ...]
    action_xy: tuple[float, float]


def select_action(
    candidates: np.ndarray, p_stable: np.ndarray, tau_stable: float, tau_cluster: float
) -> Selection:
    """Apply the decision rule to candidates (C, 2) with probabilities (C,)."""
    p = np.asarray(p_stable, dtype=float)
    feasible_mask = p >= tau_stable - TIE
    if not feasible_mask.any():
        best = _best(p, candidates)
        x, y = candidates[best]
        return Selection(False, best, (), (float(x), float(y)))
    best = _best(np.where(feasible_mask, p, -np.inf), candidates)
    in_cluster = feasible_mask & (p[best] - p <= tau_cluster + TIE)
    stable_set = tuple(int(i) for i in np.flatnonzero(in_cluster))
    centroid = candidates[list(stable_set)].mean(axis=0)
    return Selection(True, best, stable_set, (float(centroid[0]), float(centroid[1])))


def _best(p: np.ndarray, candidates: np.ndarray) -> int:
    """Of the candidates tied (within ``TIE``) for the largest Φ, the one nearest the
    grid's centre (the mean of the candidates), then the first in grid order."""
    tied = np.flatnonzero(p >= np.max(p) - TIE)
    if tied.size == 1:
        return int(tied[0])
    points = np.asarray(candidates, dtype=float)
    offsets = np.linalg.norm(points[tied] - points.mean(axis=0), axis=1)
    return int(tied[np.argmin(np.round(offsets, 9))])  # nm: symmetric cells tie exactly
