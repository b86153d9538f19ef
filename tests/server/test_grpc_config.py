"""The documented gRPC service config (retry on RESOURCE_EXHAUSTED) and keepalive work.

The JSON block of docs/client.md is parsed and given to a real channel with the
documented keepalive settings; a burst past the pool's capacity through that channel
is retried by gRPC itself, backing off by the server's ``grpc-retry-pushback-ms``.
"""

from __future__ import annotations

import json
import re
import threading
from collections.abc import Iterator
from pathlib import Path

import grpc
import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from cobra_ppm.server.app import grpc_options
from cobra_ppm.server.grpc_service import SERVICE_NAME
from cobra_ppm.server.launcher import InProcessServer, in_process
from cobra_ppm.server.settings import Settings
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb

DOCS = Path(__file__).resolve().parents[2] / "docs" / "client.md"


def documented_service_config() -> dict[str, object]:
    text = DOCS.read_text()
    blocks = re.findall(r"```json\n(.*?)```", text, flags=re.S)
    configs = [json.loads(b) for b in blocks if "retryPolicy" in b]
    assert len(configs) == 1
    return configs[0]


def _count(server: InProcessServer, name: str, **labels: str) -> float:
    text = httpx.get(f"{server.http_url}/metrics", timeout=10).text
    return sum(
        sample.value
        for family in text_string_to_metric_families(text)
        for sample in family.samples
        if sample.name == name and all(sample.labels.get(k) == v for k, v in labels.items())
    )


@pytest.fixture(scope="module")
def server() -> Iterator[InProcessServer]:
    settings = Settings(http_port=0, grpc_port=0, workers=1, cache_size=0, log_level="warning")
    with in_process(settings) as live:
        yield live


def test_the_server_sets_keepalive_and_permits_client_pings() -> None:
    options = dict(grpc_options(Settings()))
    assert options["grpc.keepalive_time_ms"] == 30_000
    assert options["grpc.keepalive_timeout_ms"] == 10_000
    assert options["grpc.keepalive_permit_without_calls"] == 1
    assert options["grpc.http2.min_ping_interval_without_data_ms"] == 10_000


def test_the_documented_retry_policy_retries_refusals_after_the_pushback(
    server: InProcessServer,
) -> None:
    config = documented_service_config()
    policy = config["methodConfig"][0]["retryPolicy"]  # type: ignore[index]
    assert "RESOURCE_EXHAUSTED" in policy["retryableStatusCodes"]
    options = [
        ("grpc.service_config", json.dumps(config)),
        ("grpc.enable_retries", 1),
        ("grpc.keepalive_time_ms", 20_000),
        ("grpc.keepalive_timeout_ms", 10_000),
        ("grpc.keepalive_permit_without_calls", 1),
    ]
    # a query of under a second on the fast path (two blocks and the placed one lie in the
    # shortcuts' envelope; a single block would take the full route, ~10x longer per
    # sample, so that no call could finish inside its 8 s)
    tower = pb.Tower(
        blocks=[pb.Block(position=[0.0, 0.0, 0.0375]), pb.Block(position=[0.02, 0.005, 0.1125])]
    )
    request = pb.NextBestActionRequest(tower=tower, samples=100, grid=[5, 5])
    codes: list[grpc.StatusCode] = []
    lock = threading.Lock()
    with grpc.insecure_channel(server.grpc_target, options=options) as channel:
        call = channel.unary_unary(
            f"/{SERVICE_NAME}/SelectNextBestAction",
            request_serializer=lambda m: m.SerializeToString(),
            response_deserializer=pb.NextBestActionResponse.FromString,
        )
        # warm, on a plain channel (the documented config caps a call at 10 s): the cost
        # model learns the query
        with grpc.insecure_channel(server.grpc_target) as plain:
            plain.unary_unary(
                f"/{SERVICE_NAME}/SelectNextBestAction",
                request_serializer=lambda m: m.SerializeToString(),
                response_deserializer=pb.NextBestActionResponse.FromString,
            )(request, timeout=120)
        refused_before = _count(server, "cobra_rejected_total", transport="grpc")

        def one(seed: int) -> None:
            mine = pb.NextBestActionRequest()
            mine.CopyFrom(request)
            mine.seed = seed
            try:
                call(mine, timeout=8.0)
                code = grpc.StatusCode.OK
            except grpc.RpcError as exc:
                code = exc.code()
            with lock:
                codes.append(code)

        threads = [threading.Thread(target=one, args=(i,)) for i in range(12)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(60)
    attempts_refused = _count(server, "cobra_rejected_total", transport="grpc") - refused_before
    late = _count(server, "cobra_requests_total", transport="grpc", status="deadline_exceeded")
    final = codes.count(grpc.StatusCode.RESOURCE_EXHAUSTED)
    print(
        f"\n12 calls through the documented policy: {sorted(c.name for c in codes)}; "
        f"{attempts_refused:.0f} attempts refused by the server"
    )
    assert grpc.StatusCode.OK in codes
    # gRPC itself retried: the server refused more attempts than calls finally failed
    assert attempts_refused > final
    assert late == 0  # nothing the server admitted ran past its deadline
