"""Deadlines: x-timeout-ms / gRPC deadline -> 504 / DEADLINE_EXCEEDED, and the work stops.

"Really cancelled" is shown by the worker: it is the same process afterwards (not
killed and replaced), and it answers the next query at once instead of finishing
the abandoned one first.

Admission refuses at once (429) a query whose own cost alone passes 0.8 x its
deadline (``tests/server/test_admission.py``). To reach the deadline path these
servers are told a next-best action costs next to nothing (``OPTIMISTIC``): a prior
that only an answered next-best action would correct, and none is answered here
but the split test's small ones. So what is shown is what happens when a prediction
is wrong: the deadline still holds, and the work is cancelled.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import grpc
import httpx
import pytest

from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1 import cobra_ppm_pb2_grpc as pb_grpc
from cobra_ppm_client.v1.convert import to_message
from tests.conftest import LiveServer, start_server
from tests.reliability.conftest import ONE_BLOCK, THREE_BLOCKS, info

# tens of seconds of one worker's time: far longer than the deadlines below. The bounds on
# wall time below leave a loaded machine room (load 6 on 2 cores): what they tell apart is
# an answer at the deadline from one after this work, not milliseconds.
SLOW_ACTION: dict[str, Any] = {
    "tower": {"blocks": THREE_BLOCKS["blocks"][:2]},
    "samples": 1000,
    "seed": 9,
    "grid": [9, 9],
}
SMALL: dict[str, Any] = {"tower": ONE_BLOCK, "samples": 2, "seed": 1}
OPTIMISTIC = {"COBRA_ACTION_PRIOR_S_PER_UNIT": "1e-9"}


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    live = start_server(
        workers=1,
        env={
            "COBRA_CACHE_SIZE": "0",
            "COBRA_MAX_TIMEOUT_S": "3",
            "COBRA_LOG_LEVEL": "info",
            **OPTIMISTIC,
        },
    )
    yield live
    live.stop()


def _small_query_seconds(server: LiveServer) -> float:
    started = time.perf_counter()
    response = httpx.post(f"{server.http_url}/v1/stability", json=SMALL, timeout=30)
    assert response.status_code == 200, response.text
    return time.perf_counter() - started


def test_x_timeout_ms_gives_504_and_the_worker_takes_the_next_job_at_once(
    server: LiveServer,
) -> None:
    before = info(server)["pool"]
    started = time.perf_counter()
    response = httpx.post(
        f"{server.http_url}/v1/next-best-action",
        json=SLOW_ACTION,
        headers={"x-timeout-ms": "400"},
        timeout=30,
    )
    answered_s = time.perf_counter() - started
    assert response.status_code == 504
    assert response.json()["error"] == {
        "code": "deadline_exceeded",
        "message": "deadline exceeded; the computation was cancelled",
    }
    assert 0.35 < answered_s < 5.0
    next_s = _small_query_seconds(server)
    print(
        f"\nREST 400 ms deadline: 504 after {answered_s * 1e3:.0f} ms, next {next_s * 1e3:.0f} ms"
    )
    assert next_s < 5.0  # not queued behind the abandoned work
    after = info(server)["pool"]
    assert after["pids"] == before["pids"]  # cancelled in place, not killed
    assert after["restarts"] == before["restarts"] == 0


def test_a_grpc_deadline_gives_deadline_exceeded_and_frees_the_worker(server: LiveServer) -> None:
    before = info(server)["pool"]
    request = to_message(SLOW_ACTION, pb.NextBestActionRequest)
    with grpc.insecure_channel(server.grpc_target) as channel:
        stub = pb_grpc.CobraPPMStub(channel)
        started = time.perf_counter()
        with pytest.raises(grpc.RpcError) as caught:
            stub.SelectNextBestAction(request, timeout=0.4)
        answered_s = time.perf_counter() - started
    assert caught.value.code() == grpc.StatusCode.DEADLINE_EXCEEDED
    assert answered_s < 5.0
    next_s = _small_query_seconds(server)
    print(f"\ngRPC 400 ms deadline: after {answered_s * 1e3:.0f} ms, next {next_s * 1e3:.0f} ms")
    assert next_s < 5.0
    after = info(server)["pool"]
    assert after["pids"] == before["pids"] and after["restarts"] == 0


def test_the_server_maximum_caps_a_longer_client_deadline(server: LiveServer) -> None:
    started = time.perf_counter()
    response = httpx.post(
        f"{server.http_url}/v1/next-best-action",
        json={**SLOW_ACTION, "seed": 10},
        headers={"x-timeout-ms": "600000"},
        timeout=30,
    )
    answered_s = time.perf_counter() - started
    assert response.status_code == 504
    print(f"\nmax_timeout_s=3 with a 600 s client deadline: 504 after {answered_s:.2f} s")
    assert 2.9 < answered_s < 10.0  # COBRA_MAX_TIMEOUT_S=3
    assert _small_query_seconds(server) < 5.0
    assert info(server)["pool"]["restarts"] == 0


@pytest.mark.parametrize("value", ["0", "-5", "abc", "nan", "inf"])
def test_a_bad_x_timeout_ms_is_422(server: LiveServer, value: str) -> None:
    response = httpx.post(
        f"{server.http_url}/v1/stability", json=SMALL, headers={"x-timeout-ms": value}, timeout=10
    )
    assert response.status_code == 422
    assert response.json()["error"]["field"] == "x-timeout-ms"


def test_a_deadline_on_a_query_split_over_two_workers_is_always_504_never_500() -> None:
    """Regression: the part cancelled after its sibling's 504 used to surface as a 500."""
    env = {"COBRA_CACHE_SIZE": "0", "COBRA_LOG_LEVEL": "warning", **OPTIMISTIC}
    live = start_server(workers=2, env=env)
    try:
        body = {**SLOW_ACTION, "samples": 6, "grid": [3, 3]}
        statuses = []
        for i in range(12):
            response = httpx.post(
                f"{live.http_url}/v1/next-best-action",
                json={**body, "seed": i},
                headers={"x-timeout-ms": str(20 + 15 * i)},
                timeout=30,
            )
            statuses.append(response.status_code)
        # once some are answered admission learns their cost and refuses (429) the ones
        # whose deadline is shorter than that: never a 500 either way
        assert set(statuses) <= {200, 429, 504} and 504 in statuses
        assert info(live)["pool"]["restarts"] == 0
    finally:
        live.stop()


def test_a_client_that_hangs_up_cancels_its_work(server: LiveServer) -> None:
    """No x-timeout-ms: the client's own timeout closes the connection; the worker stops."""
    before = info(server)["pool"]
    with pytest.raises(httpx.TimeoutException):
        httpx.post(
            f"{server.http_url}/v1/next-best-action", json={**SLOW_ACTION, "seed": 11}, timeout=0.3
        )
    time.sleep(0.1)
    next_s = _small_query_seconds(server)
    print(f"\nclient hung up after 300 ms: next query {next_s * 1e3:.0f} ms")
    assert next_s < 5.0
    after = info(server)["pool"]
    assert after["pids"] == before["pids"] and after["restarts"] == before["restarts"]
    assert '"status": "cancelled"' in server.log()
