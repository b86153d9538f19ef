"""At 3x mixed saturation an admitted request ends in an answer, not in a 504.

The overload bench in miniature (``cobra_ppm.bench.overload``): a real server with two
workers in its own process, saturation measured from outside on this machine as it
is now, then Poisson arrivals at three times that, half next-best action, with 3 s
deadlines, for at most 8 s and 240 requests.

No clock is asserted on. What holds on a busy machine too is a count: of the requests
the server admitted, it let only a few run into their deadline. Admission predicts
with the compute it measures and a slowdown it learns from real latencies (both
follow the host's load), so when other processes take the CPUs it refuses more, it
does not admit more than it can finish. The margin (5 % of the admitted, plus 2 for a
burst of contention in the middle of a run that no prediction can see coming) is what
that learning cannot absorb.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterator

import pytest

from cobra_ppm.bench import overload
from cobra_ppm.bench.service_bench import running_server
from cobra_ppm.server.launcher import LiveServer


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    with running_server(2) as live:
        yield live


def test_at_three_times_saturation_admitted_requests_are_answered_and_the_rest_refused_at_once(
    server: LiveServer,
) -> None:
    (report,) = asyncio.run(
        overload.measure(server, 2, factors=(3.0,), seconds=8.0, max_requests=240, samples=50)
    )
    print("\n" + overload.render(report))
    admitted = report.accepted + report.late_504
    assert report.sent == report.accepted + report.refused + sum(report.other.values())
    assert set(report.other) <= {"504"}  # nothing but answers, refusals and late ones
    assert report.accepted > 0 and report.refused > 0  # 3x: some served, some refused
    assert report.refused_with_retry_after == report.refused
    assert report.late_504 <= 0.05 * admitted + 2
    # the server's own count agrees with what the client saw
    assert sum(report.server_admitted_late.values()) == report.late_504
    # every answered or late request left a prediction error in /metrics
    assert report.prediction["all"]["n"] == report.accepted + report.late_504
