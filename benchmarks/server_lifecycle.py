"""Start-to-ready, first answers and stop of the server, for one or more code trees.

    python benchmarks/server_lifecycle.py --rounds 5 --workers 2 \
        --tree /path/to/other/checkout --tree .

Each round starts one server per tree (alternating, so both see the same machine), waits
for its ready file, asks one stability and seven next-best actions over REST (the first,
and the median of the other six; the answer cache is off), reads the server process's
RSS (its workers not counted), sends SIGTERM and waits for the exit. A tree is a
checkout whose ``service`` and ``client`` folders go first on the server's PYTHONPATH
(its spawned workers inherit it). Prints the median of every figure per tree and the
ratio of each tree to the first.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import httpx

from cobra_ppm.server.launcher import start_server

STABILITY = {
    "tower": {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0.01, 0, 0.1125]}]},
    "samples": 50,
    "seed": 1,
}
ACTION = {"tower": {"blocks": [{"position": [0, 0, 0.0375]}]}, "samples": 50, "seed": 1}


def one_round(tree: Path, workers: int) -> dict[str, float]:
    path = os.pathsep.join(str(tree / part) for part in ("service", "client"))
    env = {"PYTHONPATH": path, "COBRA_CACHE_SIZE": "0"}
    server = start_server(workers=workers, env=env)
    try:
        with httpx.Client(base_url=server.http_url, timeout=60) as client:
            started = time.monotonic()
            client.post("/v1/stability", json=STABILITY).raise_for_status()
            stability = time.monotonic() - started
            started = time.monotonic()
            client.post("/v1/next-best-action", json=ACTION).raise_for_status()
            action = time.monotonic() - started
            steady = []
            for seed in range(2, 8):  # the answer cache is off: every one is computed
                started = time.monotonic()
                body = {**ACTION, "seed": seed}
                client.post("/v1/next-best-action", json=body).raise_for_status()
                steady.append(time.monotonic() - started)
            rss_mb = _rss_mb(server.process.pid)
    finally:
        started = time.monotonic()
        code = server.stop()
        stop = time.monotonic() - started
    assert code == 0, server.log()[-2000:]
    return {
        "start_to_ready_s": server.start_to_ready_s,
        "first_stability_s": stability,
        "first_action_s": action,
        "action_p50_s": statistics.median(steady),
        "stop_s": stop,
        "server_rss_mb": rss_mb,
    }


def _rss_mb(pid: int) -> float:
    """The server process's resident memory (its workers not counted), MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tree", action="append", type=Path, help="checkout (repeatable)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    trees = [t.resolve() for t in (args.tree or [Path(__file__).resolve().parents[1]])]
    runs: dict[Path, list[dict[str, float]]] = {t: [] for t in trees}
    for _ in range(args.rounds):
        for tree in trees:
            runs[tree].append(one_round(tree, args.workers))
    print(f"server lifecycle, {args.workers} workers, median of {args.rounds} rounds (s)")
    first = None
    for tree, rows in runs.items():
        medians = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
        first = first or medians
        cells = "  ".join(f"{k} {v:6.3f} ({v / first[k]:.2f}x)" for k, v in medians.items())
        print(f"  {tree}: {cells}")


if __name__ == "__main__":
    main()
