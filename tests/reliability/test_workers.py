"""Crashed and hung workers: retried or 503, never a hang; replaced, counted, visible in /readyz."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from cobra_ppm.errors import DeadlineExceeded, Unavailable
from cobra_ppm.server.pool import WorkerPool
from cobra_ppm.server.settings import Settings
from tests.conftest import LiveServer, start_server
from tests.reliability.conftest import ONE_BLOCK, THREE_BLOCKS, info, metric
from tests.reliability.hanging_worker import hanging_worker_main

# seconds over two workers: each worker holds half the candidates for a while
ACTION: dict[str, Any] = {
    "tower": {"blocks": THREE_BLOCKS["blocks"][:2]},
    "samples": 150,
    "seed": 21,
    "grid": [5, 5],
}
SMALL: dict[str, Any] = {"tower": ONE_BLOCK, "samples": 2, "seed": 1}


def numbers(answer: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in answer.items() if k != "elapsed_ms"}


@pytest.fixture()
def two_workers(request: pytest.FixtureRequest) -> Iterator[LiveServer]:
    env = {"COBRA_CACHE_SIZE": "0", "COBRA_LOG_LEVEL": "info"}
    env.update(getattr(request, "param", {}))
    live = start_server(workers=2, env=env)
    yield live
    live.stop()


def _wait_ready(server: LiveServer, within_s: float = 60.0) -> float:
    started = time.monotonic()
    while time.monotonic() - started < within_s:
        if httpx.get(f"{server.http_url}/readyz", timeout=5).status_code == 200:
            return time.monotonic() - started
        time.sleep(0.1)
    raise AssertionError("not ready again")


def _kill_when_busy(server: LiveServer, pid: int, busy: int, after: float = 0.05) -> None:
    """SIGKILL ``pid`` ``after`` s once ``busy`` workers are computing (mid-job)."""
    deadline = time.monotonic() + 30
    while info(server)["pool"]["busy"] < busy:
        assert time.monotonic() < deadline, "the query never reached the workers"
        time.sleep(0.02)
    time.sleep(after)
    os.kill(pid, signal.SIGKILL)


def _post_in_thread(
    server: LiveServer, path: str, body: dict[str, Any], out: dict[str, Any]
) -> threading.Thread:
    def call() -> None:
        started = time.perf_counter()
        out["response"] = httpx.post(f"{server.http_url}{path}", json=body, timeout=120)
        out["seconds"] = time.perf_counter() - started

    thread = threading.Thread(target=call)
    thread.start()
    return thread


def test_kill_9_mid_query_is_retried_replaced_counted_and_shown_by_readyz(
    two_workers: LiveServer,
) -> None:
    server = two_workers
    reference = httpx.post(f"{server.http_url}/v1/next-best-action", json=ACTION, timeout=120)
    assert reference.status_code == 200
    pids = info(server)["pool"]["pids"]
    assert len(pids) == 2

    out: dict[str, Any] = {}
    thread = _post_in_thread(server, "/v1/next-best-action", ACTION, out)
    victim = pids[0]
    # both workers compute their share of the query; 0.25 s in (the query takes ~0.9 s)
    # the victim is past the trace and the screen and has taken states from the deal
    _kill_when_busy(server, victim, busy=2, after=0.25)
    time.sleep(0.2)
    gap = httpx.get(f"{server.http_url}/readyz", timeout=5)
    assert gap.status_code == 503
    assert gap.json()["error"]["message"] == "not ready: 1 of 2 workers up"
    # the other worker still takes new queries while the first one is replaced
    assert httpx.post(f"{server.http_url}/v1/stability", json=SMALL, timeout=60).status_code == 200
    thread.join(120)
    assert out["response"].status_code == 200, out["response"].text
    assert numbers(out["response"].json()) == numbers(reference.json())  # the retry is exact
    # the states the victim had taken from the first-come deal died with it: re-scored
    assert "scoring again with a fixed deal" in server.log()

    back_s = _wait_ready(server)
    print(
        f"\nkill -9 mid-query: answered 200 after {out['seconds']:.2f} s "
        f"(reference {reference.elapsed.total_seconds():.2f} s); ready again {back_s:.2f} s "
        "after the query"
    )
    pool = info(server)["pool"]
    assert pool["restarts"] == 1 and pool["alive"] == 2
    assert victim not in pool["pids"] and pids[1] in pool["pids"]
    assert metric(server, "cobra_worker_restarts_total") == 1
    assert metric(server, "cobra_job_retries_total", method="next_best_action") == 1
    assert "worker lost" in server.log() and "retrying a job after a worker crash" in server.log()


@pytest.mark.parametrize("two_workers", [{"COBRA_JOB_TIMEOUT_S": "3"}], indirect=True)
def test_a_stopped_worker_is_detected_by_job_timeout_and_replaced(two_workers: LiveServer) -> None:
    server = two_workers
    pids = info(server)["pool"]["pids"]
    for pid in pids:  # both hang: whichever takes the job, it hangs
        os.kill(pid, signal.SIGSTOP)
    try:
        started = time.perf_counter()
        response = httpx.post(
            f"{server.http_url}/v1/stability",
            json=SMALL,
            headers={"x-timeout-ms": "20000"},
            timeout=60,
        )
        answered_s = time.perf_counter() - started
    finally:
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):  # the hung one was killed
                os.kill(pid, signal.SIGCONT)
    assert response.status_code == 503
    assert response.json()["error"] == {
        "code": "unavailable",
        "message": "a worker hung and was replaced; try again",
    }
    # COBRA_JOB_TIMEOUT_S=3, long before the 20 s deadline (room for a loaded machine)
    assert 2.9 < answered_s < 15.0
    back_s = _wait_ready(server)
    print(f"\nSIGSTOP hang: 503 after {answered_s:.2f} s, ready again {back_s:.2f} s later")
    pool = info(server)["pool"]
    assert pool["restarts"] == 1
    assert len(set(pids) & set(pool["pids"])) == 1  # one replaced, the other resumed
    assert httpx.post(f"{server.http_url}/v1/stability", json=SMALL, timeout=60).status_code == 200
    assert "job ran past job_timeout_s=3.0" in server.log()


def test_with_one_worker_a_crash_is_retried_on_the_replacement_never_hangs() -> None:
    server = start_server(workers=1, env={"COBRA_CACHE_SIZE": "0", "COBRA_LOG_LEVEL": "warning"})
    try:
        body = {**ACTION, "samples": 60, "grid": [4, 4]}
        pid = info(server)["pool"]["pids"][0]
        out: dict[str, Any] = {}
        thread = _post_in_thread(server, "/v1/next-best-action", body, out)
        _kill_when_busy(server, pid, busy=1)
        time.sleep(0.1)
        # no worker at all: new queries are refused at once, not queued
        refused = httpx.post(f"{server.http_url}/v1/stability", json=SMALL, timeout=10)
        assert refused.status_code == 503 and refused.json()["error"]["code"] == "not_ready"
        thread.join(90)
        assert not thread.is_alive()
        assert out["response"].status_code == 200, out["response"].text
        assert len(out["response"].json()["candidates"]) == 16
        assert out["seconds"] < 60
        print(f"\none worker, kill -9: answered 200 after {out['seconds']:.2f} s")
        assert info(server)["pool"]["restarts"] == 1
        assert metric(server, "cobra_job_retries_total") == 1
    finally:
        server.stop()


def test_pool_hang_is_replaced_and_deadline_kills_an_unresponsive_worker() -> None:
    """In-process pool of test workers whose "sleep" job ignores the cancel event."""

    async def scenario() -> dict[str, Any]:
        settings = Settings(workers=1, job_timeout_s=1.0, cancel_grace_s=0.5, start_timeout_s=90)
        pool = WorkerPool(settings, worker_target=hanging_worker_main)
        await pool.start()
        facts: dict[str, Any] = {"pid0": pool.pids()[0]}
        try:
            started = time.monotonic()
            with pytest.raises(Unavailable) as hung:
                await pool.run("sleep", 30, deadline=time.monotonic() + 20)
            facts["hang_s"] = time.monotonic() - started
            facts["hang_message"] = hung.value.message
            started = time.monotonic()
            ping = await pool.run("ping", None, deadline=time.monotonic() + 60)
            facts["replacement_pid"] = ping.result
            facts["restarts_after_hang"] = pool.restarts
            started = time.monotonic()
            with pytest.raises(DeadlineExceeded):
                await pool.run("sleep", 30, deadline=time.monotonic() + 0.3)
            facts["deadline_s"] = time.monotonic() - started
            ping = await pool.run("ping", None, deadline=time.monotonic() + 60)
            facts["third_pid"] = ping.result
            facts["restarts"] = pool.restarts
        finally:
            await pool.stop()
        return facts

    facts = asyncio.run(scenario())
    assert 0.9 < facts["hang_s"] < 6.0  # job_timeout_s=1, not the 20 s deadline
    assert facts["hang_message"] == "a worker hung and was replaced; try again"
    assert facts["replacement_pid"] != facts["pid0"] and facts["restarts_after_hang"] == 1
    assert facts["deadline_s"] < 0.45  # 504 at the deadline; the kill comes after the grace
    assert facts["third_pid"] not in (facts["pid0"], facts["replacement_pid"])
    assert facts["restarts"] == 2
