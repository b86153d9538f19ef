"""Mixed stability + next-best-action load at multiples of saturation, over REST.

Measures what admission by predicted completion promises: past saturation, an
admitted request is answered within its deadline (not a 504 after the client waited
it out), the rest are refused at once (429 with ``Retry-After``), cheap stability
queries are not stuck behind next-best-action grids, and the pool still answers at
least what it answers at saturation (goodput: answers within the deadline per second).

1. Each query type is timed alone from outside (one request at a time, after a
   warm-up): its cost in pool-seconds is its median latency times the workers it
   occupies (the whole pool for a next-best-action split, one for stability), so
   the HTTP and event-loop overheads count as well as the compute.
2. Saturation is the arrival rate the pool can just serve:
   ``workers / (share_nba x cost_nba + (1 - share_nba) x cost_stability)``.
3. Requests then arrive open-loop (Poisson) at ``factor`` x that rate for
   ``seconds``, each with an ``x-timeout-ms`` deadline; bounded in count and time;
   one run per factor (1x, 2x, 3x by default), the same server throughout.
4. The server's ``/metrics`` before and after each run give what the client cannot
   see: how far the admission's predictions missed (real over predicted latency of
   each answered request, a histogram), the admitted requests the server itself
   counted late, and the pool jobs dropped because their deadline passed.
"""

from __future__ import annotations

import asyncio
import math
import random
import statistics
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import httpx
from prometheus_client.parser import text_string_to_metric_families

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
    accepted: int = 0  # answered (200)
    refused: int = 0
    # admitted, then no answer within the deadline: a 504, or a 200 that came too late
    admitted_then_late: int = 0
    late_504: int = 0
    late_200: int = 0
    other: dict[str, int] = field(default_factory=dict)
    accepted_ms: dict[str, dict[str, float]] = field(default_factory=dict)
    refused_p99_ms: float = float("nan")
    refused_with_retry_after: int = 0
    wall_s: float = 0.0
    goodput_per_s: float = 0.0  # answered within the deadline, per second
    # real over predicted latency of the answered requests (the server's histogram)
    prediction: dict[str, dict[str, float]] = field(default_factory=dict)
    server_admitted_late: dict[str, float] = field(default_factory=dict)  # by method
    jobs_dropped: float = 0.0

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


Scrape = dict[tuple[str, tuple[tuple[str, str], ...]], float]


async def _scrape(client: httpx.AsyncClient) -> Scrape:
    """The server's admission samples, by name and labels."""
    text = (await client.get("/metrics")).text
    wanted = ("cobra_admission_prediction_ratio", "cobra_admitted_late", "cobra_jobs_dropped")
    return {
        (sample.name, tuple(sorted(sample.labels.items()))): sample.value
        for family in text_string_to_metric_families(text)
        if family.name in wanted
        for sample in family.samples
    }


def _delta(before: Scrape, after: Scrape, name: str, method: str | None = None) -> float:
    return sum(
        v - before.get(k, 0.0)
        for k, v in after.items()
        if k[0] == name and (method is None or ("method", method) in k[1])
    )


def prediction_quantiles(before: Scrape, after: Scrape, method: str | None) -> dict[str, float]:
    """Quantiles of real / predicted latency over a run, read from the histogram's
    buckets (each an upper bound: "p50 1.1" is "half the answers took at most 1.1 x
    their prediction"), and the share of answers slower than predicted."""
    buckets: dict[float, float] = {}
    for (name, labels), value in after.items():
        if name != "cobra_admission_prediction_ratio_bucket":
            continue
        tags = dict(labels)
        if method is not None and tags.get("method") != method:
            continue
        le = float(tags["le"])
        buckets[le] = buckets.get(le, 0.0) + value - before.get((name, labels), 0.0)
    bounds = sorted(buckets)
    total = buckets.get(math.inf, 0.0)
    found: dict[str, float] = {"n": total}
    for q in (50, 90, 99):
        found[f"p{q}"] = next(
            (b for b in bounds if total and buckets[b] >= q / 100 * total), float("nan")
        )
    found["slower_than_predicted"] = (total - buckets.get(1.0, 0.0)) / total if total else 0.0
    return found


async def _run(
    client: httpx.AsyncClient,
    report: OverloadReport,
    pools: dict[str, list[dict[str, Any]]],
    *,
    seconds: float,
    max_requests: int,
    seed: int,
) -> None:
    rng = random.Random(seed)
    deadline_s = report.deadline_s
    latencies: dict[str, list[float]] = {m: [] for m in PATHS}
    refused_ms: list[float] = []
    headers = {"x-timeout-ms": str(int(deadline_s * 1e3))}
    in_time = 0

    async def one(method: str, body: dict[str, Any]) -> None:
        nonlocal in_time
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
                report.late_200 += 1
            else:
                in_time += 1
        elif status == "429":
            report.refused += 1
            refused_ms.append(elapsed * 1e3)
            if response is not None and response.headers.get("retry-after"):
                report.refused_with_retry_after += 1
        else:
            report.late_504 += status == "504"
            report.other[status] = report.other.get(status, 0) + 1

    before = await _scrape(client)
    tasks: list[asyncio.Task[None]] = []
    started = time.perf_counter()
    next_at = started
    while time.perf_counter() - started < seconds and len(tasks) < max_requests:
        method = "next_best_action" if rng.random() < report.share_nba else "stability"
        body = rng.choice(pools[method])
        body = {**body, "seed": rng.randrange(2**62)}  # no two alike: nothing cached
        tasks.append(asyncio.ensure_future(one(method, body)))
        next_at += rng.expovariate(report.offered_per_s)
        await asyncio.sleep(max(0.0, next_at - time.perf_counter()))
    await asyncio.gather(*tasks)
    report.wall_s = time.perf_counter() - started
    after = await _scrape(client)
    report.sent = len(tasks)
    report.admitted_then_late = report.late_504 + report.late_200
    everything = [ms for values in latencies.values() for ms in values]
    for name, values in (("all", everything), *latencies.items()):
        report.accepted_ms[name] = {
            "n": len(values),
            "p50": percentile(values, 50),
            "p99": percentile(values, 99),
        }
    report.refused_p99_ms = percentile(refused_ms, 99)
    report.goodput_per_s = in_time / report.wall_s
    report.prediction = {
        name: prediction_quantiles(before, after, None if name == "all" else name)
        for name in ("all", *PATHS)
    }
    report.server_admitted_late = {
        method: _delta(before, after, "cobra_admitted_late_total", method) for method in PATHS
    }
    report.jobs_dropped = _delta(before, after, "cobra_jobs_dropped_total")


async def measure(
    server: LiveServer,
    workers: int,
    *,
    factors: tuple[float, ...] = (1.0, 2.0, 3.0),
    deadline_s: float = 3.0,
    share_nba: float = 0.5,
    seconds: float = 20.0,
    max_requests: int = 2000,
    samples: int = 50,
    seed: int = 0,
) -> list[OverloadReport]:
    """One report per factor, in the order given, on the same server."""
    limits = httpx.Limits(max_connections=1000, max_keepalive_connections=1000)
    async with httpx.AsyncClient(base_url=server.http_url, timeout=60, limits=limits) as client:
        probes = {m: _bodies(m, 6, samples, 9000 + 100 * i) for i, m in enumerate(PATHS)}
        cost = {m: await _cost(client, m, probes[m], workers) for m in PATHS}
        per_request = share_nba * cost["next_best_action"] + (1 - share_nba) * cost["stability"]
        saturation = workers / per_request
        pools = {m: _bodies(m, 40, samples, seed + 1000 * i) for i, m in enumerate(PATHS)}
        reports = []
        for k, factor in enumerate(factors):
            report = OverloadReport(
                workers, factor, deadline_s, share_nba, cost, saturation, factor * saturation
            )
            await _run(
                client, report, pools, seconds=seconds, max_requests=max_requests, seed=seed + k
            )
            reports.append(report)
    return reports


def render(report: OverloadReport) -> str:
    a, p = report.accepted_ms, report.prediction
    lines = [
        f"mixed load at {report.factor:g}x saturation ({report.workers} workers, "
        f"{100 * report.share_nba:.0f} % next-best-action, deadline {report.deadline_s:g} s)",
        f"  cost per request: stability {report.cost_pool_s['stability'] * 1e3:.1f} pool-ms, "
        f"next-best-action {report.cost_pool_s['next_best_action'] * 1e3:.1f} pool-ms; "
        f"saturation {report.saturation_per_s:.1f}/s, offered {report.offered_per_s:.1f}/s",
        f"  sent {report.sent}: answered {report.accepted}, refused (429) {report.refused}, "
        f"other {report.other or 0}",
        f"  admitted then late: {report.admitted_then_late} "
        f"({100 * report.admitted_then_late / max(report.sent, 1):.1f} % of sent; "
        f"504 {report.late_504}, 200 past the deadline {report.late_200}); the server counted "
        + ", ".join(f"{m} {n:g}" for m, n in report.server_admitted_late.items())
        + f" late, dropped {report.jobs_dropped:g} jobs unrun",
    ]
    for name in ("all", "stability", "next_best_action"):
        lines.append(
            f"  answered {name:<17} n={a[name]['n']:<5} p50 {a[name]['p50']:8.1f} ms   "
            f"p99 {a[name]['p99']:8.1f} ms"
        )
    for name in ("all", "stability", "next_best_action"):
        q = p[name]
        bound = {k: "> 5" if q[k] == math.inf else f"<= {q[k]:g}" for k in ("p50", "p90", "p99")}
        lines.append(
            f"  real/predicted {name:<17} n={q['n']:<5g} p50 {bound['p50']:<7} "
            f"p90 {bound['p90']:<7} p99 {bound['p99']:<7} "
            f"slower than predicted {100 * q['slower_than_predicted']:.0f} %"
        )
    lines.append(
        f"  refused: p99 {report.refused_p99_ms:.1f} ms, with Retry-After "
        f"{report.refused_with_retry_after}/{report.refused}"
    )
    lines.append(
        f"  goodput {report.goodput_per_s:.2f}/s (answered within the deadline, over "
        f"{report.wall_s:.1f} s)"
    )
    return "\n".join(lines)


def render_summary(reports: list[OverloadReport]) -> str:
    """One line per factor, and the goodput against the 1x run's."""
    lines = [
        "factor  sent  answered  429  late  late/sent  stab p50 ms  nba p50 ms  goodput/s",
    ]
    for r in reports:
        lines.append(
            f"{r.factor:>5g}x {r.sent:>5} {r.accepted:>9} {r.refused:>4} "
            f"{r.admitted_then_late:>5} {100 * r.admitted_then_late / max(r.sent, 1):>8.1f} % "
            f"{r.accepted_ms['stability']['p50']:>12.0f} "
            f"{r.accepted_ms['next_best_action']['p50']:>11.0f} {r.goodput_per_s:>10.2f}"
        )
    base = next((r for r in reports if r.factor == 1.0), None)
    if base is not None and base.goodput_per_s > 0:
        for r in reports:
            if r is not base:
                lines.append(
                    f"goodput at {r.factor:g}x / at 1x: {r.goodput_per_s / base.goodput_per_s:.2f}"
                )
    return "\n".join(lines)
