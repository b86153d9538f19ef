"""gRPC health and /readyz agree at every moment: whole pool, a worker short, draining.

A real ``grpc.health.v1`` client (``Check`` and ``Watch``) against an in-process
server, with a worker killed by SIGKILL and the pool replacing it.
"""

from __future__ import annotations

import asyncio
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Future

import grpc
import httpx
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc

from cobra_ppm.server.grpc_service import SERVICE_NAME
from cobra_ppm.server.launcher import InProcessServer, in_process
from cobra_ppm.server.settings import Settings

SERVING = health_pb2.HealthCheckResponse.SERVING
NOT_SERVING = health_pb2.HealthCheckResponse.NOT_SERVING
SLOW = {
    "tower": {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.02, 0.0, 0.1125]}]},
    "samples": 400,
    "grid": [5, 5],
    "seed": 3,
}


def _settings() -> Settings:
    return Settings(http_port=0, grpc_port=0, workers=2, cache_size=0, log_level="warning")


class Watcher:
    """Streams ``Watch`` for the service in a thread, recording each status it sends."""

    def __init__(self, target: str) -> None:
        self.statuses: list[int] = []
        self._channel = grpc.insecure_channel(target)
        stub = health_pb2_grpc.HealthStub(self._channel)
        self._stream = stub.Watch(health_pb2.HealthCheckRequest(service=SERVICE_NAME))
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for response in self._stream:
                self.statuses.append(response.status)
        except grpc.RpcError:
            pass  # cancelled at close, or the server stopped

    def wait_for(self, status: int, timeout: float = 60.0) -> None:
        end = time.monotonic() + timeout
        while not self.statuses or self.statuses[-1] != status:
            assert time.monotonic() < end, f"Watch never sent {status}: {self.statuses}"
            time.sleep(0.02)

    def close(self) -> None:
        self._stream.cancel()
        self._thread.join(5)
        self._channel.close()


def _readyz(server: InProcessServer) -> bool:
    return httpx.get(f"{server.http_url}/readyz", timeout=10).status_code == 200


def _check(stub: health_pb2_grpc.HealthStub, service: str = SERVICE_NAME) -> int:
    return stub.Check(health_pb2.HealthCheckRequest(service=service), timeout=10).status


def _agree(server: InProcessServer, stub: health_pb2_grpc.HealthStub) -> bool:
    """Both say the same thing (readyz sampled on either side of Check); return it."""
    for _ in range(20):
        before = _readyz(server)
        status = _check(stub)
        overall = _check(stub, "")
        after = _readyz(server)
        if before == after:  # no change in between: Check must say the same
            assert status == overall == (SERVING if before else NOT_SERVING)
            return before
    raise AssertionError("readiness kept changing")


@pytest.fixture()
def server() -> Iterator[InProcessServer]:
    with in_process(_settings()) as live:
        yield live


def test_health_and_readyz_agree_whole_short_of_a_worker_and_after_recovery(
    server: InProcessServer,
) -> None:
    channel = grpc.insecure_channel(server.grpc_target)
    stub = health_pb2_grpc.HealthStub(channel)
    watcher = Watcher(server.grpc_target)
    try:
        watcher.wait_for(SERVING)
        assert _agree(server, stub) is True
        victim = server.call(lambda: server.service.pool.pids()[0])
        os.kill(victim, signal.SIGKILL)
        seen_short = False
        end = time.monotonic() + 90
        while time.monotonic() < end:
            ready = _agree(server, stub)
            seen_short = seen_short or not ready
            alive = server.call(lambda: server.service.pool.alive)
            if seen_short and ready and alive == 2:
                break
            time.sleep(0.02)
        assert seen_short, "the pool was never seen short of a worker"
        assert _agree(server, stub) is True
        assert server.call(lambda: server.service.pool.restarts) == 1
        watcher.wait_for(SERVING)
        assert NOT_SERVING in watcher.statuses  # Watch told of the short pool
        first_not = watcher.statuses.index(NOT_SERVING)
        assert SERVING in watcher.statuses[:first_not]
    finally:
        watcher.close()
        channel.close()


def test_health_and_readyz_agree_while_draining(server: InProcessServer) -> None:
    channel = grpc.insecure_channel(server.grpc_target)
    stub = health_pb2_grpc.HealthStub(channel)
    watcher = Watcher(server.grpc_target)
    try:
        watcher.wait_for(SERVING)
        slow: Future[httpx.Response] = Future()

        def post() -> None:
            slow.set_result(
                httpx.post(f"{server.http_url}/v1/next-best-action", json=SLOW, timeout=120)
            )

        thread = threading.Thread(target=post)
        thread.start()
        while server.call(lambda: server.service.inflight) == 0:
            time.sleep(0.01)
        drain = asyncio.run_coroutine_threadsafe(server.running.shutdown(60.0), server.loop)
        while not server.call(lambda: server.service.draining):
            time.sleep(0.01)
        assert server.call(lambda: server.service.inflight) == 1  # still answering it
        assert _agree(server, stub) is False
        refused = httpx.get(f"{server.http_url}/readyz", timeout=10)
        assert refused.status_code == 503 and refused.headers["connection"] == "close"
        watcher.wait_for(NOT_SERVING)
        thread.join(120)
        answered = slow.result()
        assert answered.status_code == 200  # the admitted request was answered
        # answered while draining: the client is told not to reuse the connection
        assert answered.headers["connection"] == "close"
        assert drain.result(60) is True
    finally:
        watcher.close()
        channel.close()
