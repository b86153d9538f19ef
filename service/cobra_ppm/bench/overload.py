"""Mixed stability + next-best-action load at a multiple of saturation, over REST.

Measures what admission by cost promises: past saturation, every accepted request
is answered within its deadline and the rest are refused at once (429 with
``Retry-After``), instead of queueing until a 504.

1. Each query type is timed alone from outside (one request at a time, after a
   warm-up): its cost in pool-seconds is its median latency times the workers it
   occupies (the whole pool for a next-best-action split, one for stability), so
   the HTTP and event-loop overheads count as well as the compute.
2. Saturation is the arrival rate the pool can just serve:
   ``workers / (share_nba x cost_nba + (1 - share_nba) x cost_stability)``.
3. Requests then arrive open-loop (Poisson) at ``factor`` x that rate for
   ``seconds``, each with an ``x-timeout-ms`` deadline; bounded in count and time.
"""

from __future__ import annotations

import asyncio
import random
import statistics
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import httpx

from cobra_ppm.bench.service_bench import action_body, stability_body
from cobra_ppm.bench.workload import action_towers, percentile, stability_towers
from cobra_ppm.server.launcher import LiveServer

PATHS = {"stability": "/v1/stability", "next_best_action": "/v1/next-best-action"}


@dataclass
class OverloadReport:
    workers: int
    factor: float
    deadline_s: float
    share_nba: float
    cost_pool_s: dict[str, float]
    saturation_per_s: float
    offered_per_s: float
    sent: int = 0
    accepted: int = 0
    refused: int = 0
    accepted_past_deadline: int = 0
    other: dict[str, int] = field(default_factory=dict)
    accepted_ms: dict[str, dict[str, float]] = field(default_factory=dict)
    refused_p99_ms: float = float("nan")
    refused_with_retry_after: int = 0
    goodput_per_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _bodies(method: str, count: int, samples: int, seed: int) -> list[dict[str, Any]]:
    if method == "stability":
        return [stability_body(t, seed + i, samples) for i, t in enumerate(stability_towers(count))]
    return [action_body(t, seed + i, samples) for i, t in enumerate(action_towers(count))]


async def _cost(
    client: httpx.AsyncClient, method: str, bodies: list[dict[str, Any]], workers: int
) -> float:
    """Pool-seconds of one request: median latency alone x the workers it occupies."""
    await client.post(PATHS[method], json=bodies[0])  # warm-up
    latencies = []
    for body in bodies[1:]:
        began = time.perf_counter()
        (await client.post(PATHS[method], json=body)).raise_for_status()
        latencies.append(time.perf_counter() - began)
    occupied = workers if method == "next_best_action" else 1
    return statistics.median(latencies) * occupied


async def measure(
    server: LiveServer,
    workers: int,
    *,
    factor: float = 3.0,
    deadline_s: float = 3.0,
    share_nba: float = 0.5,
    seconds: float = 20.0,
    max_requests: int = 2000,
    samples: int = 50,
    seed: int = 0,
) -> OverloadReport:
    limits = httpx.Limits(max_connections=1000, max_keepalive_connections=1000)
    async with httpx.AsyncClient(base_url=server.http_url, timeout=60, limits=limits) as client:
        probes = {m: _bodies(m, 6, samples, 9000 + 100 * i) for i, m in enumerate(PATHS)}
        cost = {m: await _cost(client, m, probes[m], workers) for m in PATHS}
        per_request = share_nba * cost["next_best_action"] + (1 - share_nba) * cost["stability"]
        saturation = workers / per_request
        report = OverloadReport(
            workers, factor, deadline_s, share_nba, cost, saturation, factor * saturation
        )
        pools = {m: _bodies(m, 40, samples, seed + 1000 * i) for i, m in enumerate(PATHS)}
        rng = random.Random(seed)
        latencies: dict[str, list[float]] = {m: [] for m in PATHS}
        refused_ms: list[float] = []
        headers = {"x-timeout-ms": str(int(deadline_s * 1e3))}

        async def one(method: str, body: dict[str, Any]) -> None:
            began = time.perf_counter()
            try:
                response = await client.post(PATHS[method], json=body, headers=headers)
                status = str(response.status_code)
            except httpx.HTTPError as exc:
                response, status = None, type(exc).__name__
            elapsed = time.perf_counter() - began
            if status == "200":
                report.accepted += 1
                latencies[method].append(elapsed * 1e3)
                if elapsed > deadline_s:
                    report.accepted_past_deadline += 1
            elif status == "429":
                report.refused += 1
                refused_ms.append(elapsed * 1e3)
                if response is not None and response.headers.get("retry-after"):
                    report.refused_with_retry_after += 1
            else:
                if status == "504":
                    report.accepted_past_deadline += 1
                report.other[status] = report.other.get(status, 0) + 1

        tasks: list[asyncio.Task[None]] = []
        started = time.perf_counter()
        next_at = started
        while time.perf_counter() - started < seconds and len(tasks) < max_requests:
            method = "next_best_action" if rng.random() < share_nba else "stability"
            body = rng.choice(pools[method])
            body = {**body, "seed": rng.randrange(2**62)}  # no two alike: nothing cached
            tasks.append(asyncio.ensure_future(one(method, body)))
            next_at += rng.expovariate(report.offered_per_s)
            await asyncio.sleep(max(0.0, next_at - time.perf_counter()))
        await asyncio.gather(*tasks)
        wall = time.perf_counter() - started
    report.sent = len(tasks)
    everything = [ms for values in latencies.values() for ms in values]
    for name, values in (("all", everything), *latencies.items()):
        report.accepted_ms[name] = {
            "n": len(values),
            "p50": percentile(values, 50),
            "p99": percentile(values, 99),
        }
    report.refused_p99_ms = percentile(refused_ms, 99)
    report.goodput_per_s = report.accepted / wall
    return report


def render(report: OverloadReport) -> str:
    a = report.accepted_ms
    lines = [
        f"mixed load at {report.factor:g}x saturation ({report.workers} workers, "
        f"{100 * report.share_nba:.0f} % next-best-action, deadline {report.deadline_s:g} s)",
        f"  cost per request: stability {report.cost_pool_s['stability'] * 1e3:.1f} pool-ms, "
        f"next-best-action {report.cost_pool_s['next_best_action'] * 1e3:.1f} pool-ms; "
        f"saturation {report.saturation_per_s:.1f}/s, offered {report.offered_per_s:.1f}/s",
        f"  sent {report.sent}: accepted {report.accepted}, refused (429) {report.refused}, "
        f"other {report.other or 0}",
    ]
    for name in ("all", "stability", "next_best_action"):
        lines.append(
            f"  accepted {name:<17} n={a[name]['n']:<5} p50 {a[name]['p50']:8.1f} ms   "
            f"p99 {a[name]['p99']:8.1f} ms"
        )
    lines.append(
        f"  refused: p99 {report.refused_p99_ms:.1f} ms, with Retry-After "
        f"{report.refused_with_retry_after}/{report.refused}"
    )
    lines.append(
        f"  accepted past the deadline: {report.accepted_past_deadline}; "
        f"goodput {report.goodput_per_s:.1f}/s"
    )
    return "\n".join(lines)
