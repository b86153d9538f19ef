"""Fuzzing the live server: zero 5xx / INTERNAL, and still ready afterwards.

A few hundred cases here (bounded to well under a minute on two cores);
``python benchmarks/fuzz.py`` runs thousands with the same generators.
"""

from __future__ import annotations

import httpx

from tests.conftest import LiveServer
from tests.reliability.conftest import metric
from tests.reliability.fuzzing import fuzz_grpc, fuzz_rest


def test_schemathesis_on_the_live_openapi_finds_no_server_error(tiny_server: LiveServer) -> None:
    report = fuzz_rest(tiny_server.http_url, 220)
    print(report.summary())
    assert report.cases >= 200
    assert report.failures == []
    assert report.statuses["200"] > 20  # the limits in the schema make valid cases real
    assert report.statuses["422"] > 50
    assert httpx.get(f"{tiny_server.http_url}/readyz").status_code == 200


def test_hypothesis_grpc_messages_and_garbage_get_no_internal(tiny_server: LiveServer) -> None:
    report = fuzz_grpc(tiny_server.grpc_target, 400)
    print(report.summary())
    assert report.cases == 400
    assert report.failures == []
    assert report.statuses["OK"] > 10 and report.statuses["INVALID_ARGUMENT"] > 200
    assert httpx.get(f"{tiny_server.http_url}/readyz").status_code == 200


def test_after_fuzzing_no_request_was_internal_and_no_worker_restarted(
    tiny_server: LiveServer,
) -> None:
    assert metric(tiny_server, "cobra_requests_total", status="internal") == 0
    assert metric(tiny_server, "cobra_worker_restarts_total") == 0
    assert metric(tiny_server, "cobra_requests_total", status="ok") > 30
