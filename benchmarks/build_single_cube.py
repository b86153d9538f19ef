"""The robot loop's first placement (docs/evaluation.md): Φ over the grid on one cube.

Prints, for the model told the paper's averages (isotropic) and told Table I per axis,
Φ of every 5 x 5 cell on a single cube at the origin, Φ at the centre, the chosen
action, feasibility and the stable set; and the Gaussian estimate of P(stand) at the
perceived centre with the world's and the model's noise, from the cube's tipping
offset in MuJoCo (3.65 cm, measured with ``release``).

    .venv/bin/python benchmarks/build_single_cube.py --samples 400
"""

from __future__ import annotations

import argparse
import math
import time

from cobra_ppm.evaluation.model_target import local_answer
from cobra_ppm.evaluation.noise import (
    ISOTROPIC_ACTION_SIGMA,
    ISOTROPIC_OBSERVATION_SIGMA,
    TABLE_I_ACTION_SIGMA,
    TABLE_I_OBSERVATION_SIGMA,
    model_noise,
)

TIPPING_OFFSET_M = 0.0365


def p_stand_at_centre(observation: tuple[float, ...], action: tuple[float, ...]) -> float:
    """P(|x| and |y| stay within the tipping offset) for Gaussian perception + placement."""
    sx, sy = math.hypot(observation[0], action[0]), math.hypot(observation[1], action[1])
    half = TIPPING_OFFSET_M / math.sqrt(2)
    return math.erf(half / sx) * math.erf(half / sy)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=400)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    world = p_stand_at_centre(TABLE_I_OBSERVATION_SIGMA, TABLE_I_ACTION_SIGMA)
    told = p_stand_at_centre((ISOTROPIC_OBSERVATION_SIGMA,) * 3, (ISOTROPIC_ACTION_SIGMA,) * 3)
    print(f"Gaussian P(stand at the perceived centre): world {world:.3f}, told {told:.3f}")
    tower = {"blocks": [{"position": [0.0, 0.0, 0.0375]}]}
    for name in ("isotropic", "anisotropic"):
        body = {
            "tower": tower,
            "grid": [5, 5],
            "samples": args.samples,
            "seed": args.seed,
            "noise": model_noise(name).to_dict(),  # type: ignore[arg-type]
            "tau_stable": 0.8,
            "tau_cluster": 0.2,
        }
        started = time.perf_counter()
        reply = local_answer("next_best_action", body)
        action = reply["action"]
        print(
            f"model noise {name}: Φ(centre) {reply['baseline']['p_stable']:.3f}, action "
            f"({action['x'] * 1e3:+.1f}, {action['y'] * 1e3:+.1f}) mm, feasible "
            f"{reply['feasible']}, stable set {reply['stable_set']} "
            f"({time.perf_counter() - started:.1f} s)"
        )
        phis = [c["p_stable"] for c in reply["candidates"]]
        for row in range(5):
            print("   ", " ".join(f"{p:.2f}" for p in phis[row * 5 : (row + 1) * 5]))


if __name__ == "__main__":
    main()
