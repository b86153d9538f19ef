"""Overload: bounded admission, immediate 429 / RESOURCE_EXHAUSTED past it, a 3x run.

Saturation is ``max_inflight`` requests at once; the run holds three times that
many closed-loop clients on one worker. Every accepted request must be answered
with the right numbers, the rejected ones at once with Retry-After, the accepted
latency bounded by the queue (max_inflight x the service time), and every
rejection counted in ``cobra_rejected_total``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.conftest import LiveServer, start_server
from tests.reliability.conftest import THREE_BLOCKS, info, metric
from tests.reliability.load import answer_numbers, join, percentile, run_load

MAX_INFLIGHT = 4
QUERY: dict[str, Any] = {"tower": THREE_BLOCKS, "samples": 60, "seed": 5}


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    live = start_server(
        workers=1,
        env={
            "COBRA_MAX_INFLIGHT": str(MAX_INFLIGHT),
            "COBRA_CACHE_SIZE": "0",
            "COBRA_LOG_LEVEL": "warning",
        },
    )
    yield live
    live.stop()


def test_three_times_saturation_rejects_at_once_and_answers_every_accepted_request(
    server: LiveServer,
) -> None:
    reference = httpx.post(f"{server.http_url}/v1/stability", json=QUERY, timeout=60)
    assert reference.status_code == 200
    service_s = []
    for _ in range(3):
        started = time.perf_counter()
        httpx.post(f"{server.http_url}/v1/stability", json=QUERY, timeout=60).raise_for_status()
        service_s.append(time.perf_counter() - started)
    service = statistics.median(service_s)

    result, threads = run_load(
        server.http_url,
        server.grpc_target,
        QUERY,
        rest_clients=3 * MAX_INFLIGHT - 3,
        grpc_clients=3,
        count=40,
        seconds=8.0,
        pause_s=0.02,
    )
    join(threads, 90)

    statuses = result.statuses()
    accepted = result.accepted()
    rejected = [o for o in result.outcomes if o.status in ("429", "RESOURCE_EXHAUSTED")]
    other = [o for o in result.outcomes if o.answer is None and o not in rejected]
    expected = answer_numbers(reference.json())
    p99 = percentile([o.seconds for o in accepted], 0.99)
    reject_p99 = percentile([o.seconds for o in rejected], 0.99)
    print(
        f"\n3x saturation: {len(result.outcomes)} requests, {statuses}; "
        f"service {service * 1e3:.0f} ms, "
        f"accepted p50 {percentile([o.seconds for o in accepted], 0.5) * 1e3:.0f} ms "
        f"p99 {p99 * 1e3:.0f} ms, rejection p99 {reject_p99 * 1e3:.1f} ms"
    )
    assert other == []  # no 5xx, no transport error, no timeout
    assert len(accepted) >= 10 and len(rejected) >= 10
    assert all(o.answer == expected for o in accepted)  # every accepted one is right
    assert all(o.code == "overloaded" and o.retry_after == "1" for o in rejected)
    assert reject_p99 < 0.25  # refused at once, never queued
    assert p99 < MAX_INFLIGHT * service * 2 + 0.5  # the queue bounds the wait
    counted = metric(server, "cobra_rejected_total", reason="overloaded")
    assert counted == len(rejected)
    assert httpx.get(f"{server.http_url}/readyz").status_code == 200
    assert info(server)["pool"]["restarts"] == 0
