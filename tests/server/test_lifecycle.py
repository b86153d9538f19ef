"""Readiness while starting, and graceful shutdown on SIGTERM with a request in flight."""

from __future__ import annotations

import signal
import socket
import threading
import time

import httpx

from tests.conftest import start_server


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_readyz_is_503_before_the_pool_is_up_and_200_after():
    port = free_port()
    server = start_server(workers=1, http_port=port, wait=False)
    url = f"http://127.0.0.1:{port}"
    try:
        statuses = []
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            try:
                live = httpx.get(f"{url}/healthz", timeout=2)
                ready = httpx.get(f"{url}/readyz", timeout=2)
            except httpx.TransportError:
                time.sleep(0.05)
                continue
            assert live.status_code == 200
            statuses.append(ready.status_code)
            if ready.status_code == 200:
                break
            time.sleep(0.05)
        assert statuses[0] == 503, statuses[:3]
        assert statuses[-1] == 200
        assert httpx.get(f"{url}/readyz").json()["status"] == "ready"
    finally:
        server.stop()


def test_sigterm_lets_the_in_flight_request_finish_and_exits_0():
    server = start_server(workers=1)
    body = {
        "tower": {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0.03, 0, 0.1125]}]},
        "samples": 50,
        "seed": 5,
        "grid": [5, 5],
    }
    result: dict = {}

    def call() -> None:
        result["response"] = httpx.post(
            f"{server.http_url}/v1/next-best-action", json=body, timeout=120
        )

    thread = threading.Thread(target=call)
    thread.start()
    deadline = time.monotonic() + 30
    while httpx.get(f"{server.http_url}/v1/info", timeout=5).json()["pool"]["busy"] < 1:
        assert time.monotonic() < deadline, "the request never reached the worker"
        time.sleep(0.01)  # wait until the request is admitted and computing
    server.process.send_signal(signal.SIGTERM)
    time.sleep(0.2)
    try:
        refused = httpx.post(
            f"{server.http_url}/v1/stability",
            json={"tower": body["tower"], "samples": 2},
            timeout=10,
        )
        assert refused.status_code == 503
        assert refused.json()["error"]["code"] == "not_ready"
    except httpx.TransportError:
        pass  # the listener may already be closed: also a refusal
    thread.join(120)
    assert result["response"].status_code == 200
    assert len(result["response"].json()["candidates"]) == 25
    assert server.process.wait(60) == 0
    assert '"drained": true' in server.log()
