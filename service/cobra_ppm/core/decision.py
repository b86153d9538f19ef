"""The next-best-action decision rule of SPEC §3 (paper §V-E.2), pure numpy.

Given every candidate's success probability Φ_a:

1. ``A_tau = {a : Φ_a >= tau_stable}``;
2. ``a* = argmax Φ_a`` over ``A_tau``;
3. ``A_stable = {a in A_tau : Φ_a* - Φ_a <= tau_cluster}``;
4. the chosen action is the centroid (mean x, mean y) of ``A_stable``.

If ``A_tau`` is empty the answer is infeasible: the argmax over all candidates
is the fallback action and the stable set is empty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    feasible_mask = p >= tau_stable
    if not feasible_mask.any():
        best = int(np.argmax(p))
        x, y = candidates[best]
        return Selection(False, best, (), (float(x), float(y)))
    masked = np.where(feasible_mask, p, -np.inf)
    best = int(np.argmax(masked))
    in_cluster = feasible_mask & (p[best] - p <= tau_cluster + 1e-12)
    stable_set = tuple(int(i) for i in np.flatnonzero(in_cluster))
    centroid = candidates[list(stable_set)].mean(axis=0)
    return Selection(True, best, stable_set, (float(centroid[0]), float(centroid[1])))
