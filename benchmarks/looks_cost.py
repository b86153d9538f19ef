"""What several looks cost: a K-look stability query against a one-look query.

Draws Task-1 towers (SPEC §4), perceives each K times with Table I noise, and
times the same stability query (same tower, same seed, 50 samples, per-axis model
noise, the service's fast path) with the first look only and with all K looks,
alternating the two so that the shared machine's load falls on both alike. Prints
the median and mean wall time of each and their ratio, side by side, in one run.

    python benchmarks/looks_cost.py --towers 200 --looks 4
    python benchmarks/looks_cost.py --towers 100 --looks 4 --url http://127.0.0.1:8000

The issue's target: a 4-look query costs at most 1.5x a one-look query. The extra
work of K looks is the likelihood of K observations (microseconds); the rollouts,
which are the cost, are the same number of samples either way.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

from cobra_ppm.evaluation.noise import model_noise
from cobra_ppm.evaluation.stability_task import StabilitySettings, perceive_case


def bodies(towers: int, looks: int, samples: int, seed: int) -> list[tuple[dict, dict]]:
    settings = StabilitySettings(
        towers=towers, samples=samples, seed=seed, looks=looks, model_noise="anisotropic"
    )
    pairs = []
    for index in range(towers):
        body = perceive_case((index, settings))["body"]
        one = {k: v for k, v in body.items() if k != "observations"}
        one["tower"] = body["observations"][0]
        pairs.append((one, body))
    return pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--towers", type=int, default=200)
    parser.add_argument("--looks", type=int, default=4)
    parser.add_argument("--samples", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--url", help="time a deployed service over REST instead")
    args = parser.parse_args()
    if args.looks < 2:
        parser.error("--looks must be at least 2")
    pairs = bodies(args.towers, args.looks, args.samples, args.seed)
    ask = _asker(args.url)
    ask(pairs[0][0])  # warm-up: engines built, code paths loaded
    times: dict[str, list[float]] = {"one": [], "many": []}
    ess: dict[str, list[float]] = {"one": [], "many": []}
    for i, (one, many) in enumerate(pairs):
        order = [("one", one), ("many", many)] if i % 2 == 0 else [("many", many), ("one", one)]
        for name, body in order:
            started = time.perf_counter()
            answer = ask(body)
            times[name].append((time.perf_counter() - started) * 1e3)
            ess[name].append(answer["ess"])
    median = {k: float(np.median(v)) for k, v in times.items()}
    mean = {k: float(np.mean(v)) for k, v in times.items()}
    print(
        json.dumps(
            {
                "towers": args.towers,
                "looks": args.looks,
                "samples": args.samples,
                "where": args.url or "in-process Reasoner (fast path)",
                "noise": model_noise("anisotropic").to_dict()["observation_sigma"],
                "median_ms": {"1 look": median["one"], f"{args.looks} looks": median["many"]},
                "mean_ms": {"1 look": mean["one"], f"{args.looks} looks": mean["many"]},
                "ratio_median": median["many"] / median["one"],
                "ratio_mean": mean["many"] / mean["one"],
                "mean_ess": {
                    "1 look": np.mean(ess["one"]),
                    f"{args.looks} looks": np.mean(ess["many"]),
                },
            },
            indent=1,
        )
    )


def _asker(url: str | None) -> Any:
    if url is not None:
        import httpx

        client = httpx.Client(base_url=url, timeout=120)

        def remote(body: dict) -> dict:
            response = client.post("/v1/stability", json=body)
            response.raise_for_status()
            return dict(response.json())

        return remote
    from cobra_ppm.evaluation.model_target import local_answer

    return lambda body: local_answer("stability", body)


if __name__ == "__main__":
    main()
