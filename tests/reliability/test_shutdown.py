"""Graceful shutdown under load: SIGTERM loses no accepted request.

Clients on both transports hammer a two-worker server; SIGTERM lands mid-run. A
request is either refused (503 not_ready / UNAVAILABLE, or the connection is
refused once the listener closes) or answered with the right numbers, and the
server's own count of answered requests equals what the clients received.
"""

from __future__ import annotations

import signal
import time
from typing import Any

import httpx

from tests.conftest import start_server
from tests.reliability.conftest import THREE_BLOCKS
from tests.reliability.load import answer_numbers, join, run_load

QUERY: dict[str, Any] = {"tower": THREE_BLOCKS, "samples": 40, "seed": 8}
# CANCELLED: a call that reached gRPC in the instant its listener stopped (the log
# check below shows no admitted request ended that way)
REFUSALS = {
    "rest:503",
    "grpc:UNAVAILABLE",
    "grpc:CANCELLED",
    "rest:transport-error:ConnectError",
}


def test_sigterm_during_a_load_run_loses_no_accepted_request() -> None:
    server = start_server(workers=2, env={"COBRA_CACHE_SIZE": "0", "COBRA_LOG_LEVEL": "info"})
    reference = httpx.post(f"{server.http_url}/v1/stability", json=QUERY, timeout=60)
    assert reference.status_code == 200
    expected = answer_numbers(reference.json())

    result, threads = run_load(
        server.http_url,
        server.grpc_target,
        QUERY,
        rest_clients=6,
        grpc_clients=2,
        count=200,
        seconds=20.0,
        stop_on_refusal=True,
    )
    time.sleep(2.0)
    in_flight_at_term = sum(1 for t in threads if t.is_alive())
    server.process.send_signal(signal.SIGTERM)
    join(threads, 60)
    exit_code = server.process.wait(60)

    statuses = result.statuses()
    accepted = result.accepted()
    print(f"\nSIGTERM under load: {statuses}")
    assert in_flight_at_term == 8
    assert exit_code == 0
    assert all(o.answer == expected for o in accepted)
    assert len(accepted) > 10
    unexpected = {k: v for k, v in statuses.items() if k not in {"rest:200", "grpc:OK", *REFUSALS}}
    assert unexpected == {}
    refused_codes = {o.code for o in result.outcomes if o.status in ("503", "UNAVAILABLE")}
    assert refused_codes <= {"not_ready", None}  # None: gRPC refused at the transport
    log = server.log()
    answered_by_server = log.count('"status": "ok"')
    assert answered_by_server == len(accepted) + 1  # + the reference request
    request_lines = log.count('"msg": "request"')
    assert request_lines == answered_by_server + log.count('"status": "not_ready"')
    assert '"drained": true' in log
