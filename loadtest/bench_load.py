"""Closed-loop load benchmark: throughput and p50/p95/p99 latency per query type and transport.

For each transport (REST, gRPC) and each query (stability, next-best-action) in
turn, ``--concurrency`` callers send random towers back to back (each waits for
its answer before sending the next) until ``--requests`` answers have come back
or ``--duration`` seconds have passed, whichever is first. Nothing is retried:
a rejection (429/503) counts as an error, so the figures say what the server
itself sustains.

Example (server on the default ports)::

    python loadtest/bench_load.py --http http://127.0.0.1:8000 --grpc 127.0.0.1:50051 \\
        --concurrency 4 --requests 100 --duration 60 --json results/bench_load.json

Latency is measured at the client, end to end (queueing in the server included);
throughput is answered requests per second of wall time for that phase.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import random
import sys
import time
from collections import Counter
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from towers import LoadShape, next_best_action_body, stability_body

from cobra_ppm_client import (
    AsyncGrpcClient,
    AsyncHttpClient,
    CobraClientError,
    NextBestActionRequest,
    RetryPolicy,
    StabilityRequest,
)

QUERIES = ("stability", "next-best-action")


def percentile(values: Sequence[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100) of ``values``; NaN when empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[rank - 1]


@dataclass
class PhaseResult:
    """Figures of one (transport, query) phase."""

    transport: str
    query: str
    concurrency: int
    ok: int = 0
    errors: int = 0
    error_kinds: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0
    throughput_rps: float = 0.0
    p50_ms: float = math.nan
    p95_ms: float = math.nan
    p99_ms: float = math.nan
    mean_ms: float = math.nan
    server_elapsed_p50_ms: float = math.nan

    def row(self) -> str:
        return (
            f"{self.transport:<5} {self.query:<17} {self.concurrency:>4} {self.ok:>6} "
            f"{self.errors:>6} {self.throughput_rps:>8.2f} {self.p50_ms:>9.1f} "
            f"{self.p95_ms:>9.1f} {self.p99_ms:>9.1f}"
        )


HEADER = (
    f"{'proto':<5} {'query':<17} {'conc':>4} {'ok':>6} {'errors':>6} {'req/s':>8} "
    f"{'p50 ms':>9} {'p95 ms':>9} {'p99 ms':>9}"
)

Send = Callable[[StabilityRequest | NextBestActionRequest], Awaitable[Any]]


async def run_phase(
    transport: str,
    query: str,
    send: Send,
    *,
    concurrency: int,
    requests: int,
    duration: float,
    shape: LoadShape,
    rng: random.Random,
) -> PhaseResult:
    """``concurrency`` closed-loop callers until ``requests`` answers or ``duration`` s."""
    latencies: list[float] = []
    server_ms: list[float] = []
    errors: Counter[str] = Counter()
    started = time.perf_counter()
    end = started + duration
    issued = 0

    def next_request() -> StabilityRequest | NextBestActionRequest:
        if query == "stability":
            return StabilityRequest.from_dict(stability_body(rng, shape))
        return NextBestActionRequest.from_dict(next_best_action_body(rng, shape))

    async def caller() -> None:
        nonlocal issued
        while issued < requests and time.perf_counter() < end:
            issued += 1
            request = next_request()
            sent = time.perf_counter()
            try:
                answer = await send(request)
            except CobraClientError as exc:
                errors[type(exc).__name__] += 1
                continue
            latencies.append((time.perf_counter() - sent) * 1000.0)
            server_ms.append(answer.elapsed_ms)

    await asyncio.gather(*(caller() for _ in range(concurrency)))
    wall = time.perf_counter() - started
    return PhaseResult(
        transport=transport,
        query=query,
        concurrency=concurrency,
        ok=len(latencies),
        errors=sum(errors.values()),
        error_kinds=dict(errors),
        wall_s=round(wall, 3),
        throughput_rps=len(latencies) / wall if wall > 0 else 0.0,
        p50_ms=percentile(latencies, 50),
        p95_ms=percentile(latencies, 95),
        p99_ms=percentile(latencies, 99),
        mean_ms=sum(latencies) / len(latencies) if latencies else math.nan,
        server_elapsed_p50_ms=percentile(server_ms, 50),
    )


async def bench(args: argparse.Namespace) -> list[PhaseResult]:
    shape = LoadShape(
        stability_samples=args.samples,
        nba_samples=args.nba_samples,
        grid=args.grid,
        max_blocks=args.max_blocks,
    )
    rng = random.Random(args.seed)
    results: list[PhaseResult] = []
    policy = RetryPolicy.none()
    transports: list[tuple[str, Any]] = []
    if args.http:
        transports.append(("rest", AsyncHttpClient(args.http, timeout=args.timeout, retry=policy)))
    if args.grpc:
        transports.append(("grpc", AsyncGrpcClient(args.grpc, timeout=args.timeout, retry=policy)))
    for name, client in transports:
        async with client:
            # one untimed call per query type: connection set-up and worker warm-up
            await client.send(StabilityRequest.from_dict(stability_body(rng, shape)))
            await client.send(NextBestActionRequest.from_dict(next_best_action_body(rng, shape)))
            for query in args.queries:
                result = await run_phase(
                    name,
                    query,
                    client.send,
                    concurrency=args.concurrency,
                    requests=args.requests,
                    duration=args.duration,
                    shape=shape,
                    rng=rng,
                )
                print(result.row(), flush=True)
                results.append(result)
    return results


def _grid(text: str) -> tuple[int, int]:
    rows, _, cols = text.lower().replace(",", "x").partition("x")
    return int(rows), int(cols or rows)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--http", help="REST base URL, e.g. http://127.0.0.1:8000")
    parser.add_argument("--grpc", help="gRPC target, e.g. 127.0.0.1:50051")
    parser.add_argument("--concurrency", type=int, default=4, help="callers in flight")
    parser.add_argument("--requests", type=int, default=100, help="answers per phase (max)")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per phase (max)")
    parser.add_argument("--samples", type=int, default=20, help="samples per stability query")
    parser.add_argument("--nba-samples", type=int, default=10, help="samples per NBA query")
    parser.add_argument("--grid", type=_grid, default=(3, 3), help="NBA grid, e.g. 3x3")
    parser.add_argument("--max-blocks", type=int, default=4, help="tallest tower drawn")
    parser.add_argument(
        "--queries", nargs="+", choices=QUERIES, default=list(QUERIES), help="which queries"
    )
    parser.add_argument("--timeout", type=float, default=60.0, help="per-request deadline (s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the tower generator")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if not (args.http or args.grpc):
        parser.error("give --http URL and/or --grpc HOST:PORT")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    print(HEADER, flush=True)
    try:
        results = asyncio.run(bench(args))
    except CobraClientError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        document = {
            "settings": {
                "concurrency": args.concurrency,
                "requests": args.requests,
                "duration_s": args.duration,
                "samples": args.samples,
                "nba_samples": args.nba_samples,
                "grid": list(args.grid),
            },
            "phases": [asdict(r) for r in results],
        }
        args.json.write_text(json.dumps(document, indent=2, allow_nan=True))
    return 1 if any(r.errors for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
