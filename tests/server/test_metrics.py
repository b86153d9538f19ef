"""/metrics passes ``promtool check metrics``, and every refusal is counted.

401, 413 and 422 are refused by the REST middleware and FastAPI's validation before
the service is reached; they are counted all the same, as on gRPC.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Iterator

import grpc
import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from cobra_ppm import __version__
from cobra_ppm.server.grpc_service import SERVICE_NAME
from cobra_ppm.server.launcher import InProcessServer, in_process
from cobra_ppm.server.settings import Settings
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb

KEY = "metrics-test-key"
AUTH = {"authorization": f"Bearer {KEY}"}
SMALL = {"tower": {"blocks": [{"position": [0.0, 0.0, 0.0375]}]}, "samples": 2, "seed": 1}
PROMTOOL = shutil.which("promtool") or "/usr/bin/promtool"


@pytest.fixture(scope="module")
def server() -> Iterator[InProcessServer]:
    settings = Settings(
        http_port=0,
        grpc_port=0,
        workers=1,
        api_keys=[KEY],
        max_body_bytes=2048,
        log_level="warning",
    )
    with in_process(settings) as live:
        yield live


def _metrics(server: InProcessServer) -> str:
    response = httpx.get(f"{server.http_url}/metrics", headers=AUTH, timeout=10)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain")
    return response.text


def _rejected(text: str, transport: str, reason: str) -> float:
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == "cobra_rejected_total" and sample.labels == {
                "transport": transport,
                "reason": reason,
            }:
                return sample.value
    return 0.0


def test_promtool_check_metrics_on_live_metrics_prints_nothing(server: InProcessServer) -> None:
    url = f"{server.http_url}/v1/stability"
    httpx.post(url, json=SMALL, headers=AUTH, timeout=60).raise_for_status()
    text = _metrics(server)
    checked = subprocess.run(
        [PROMTOOL, "check", "metrics"], input=text, capture_output=True, text=True, timeout=60
    )
    assert (checked.returncode, checked.stdout, checked.stderr) == (0, "", "")


def test_promtool_would_flag_a_gauge_named_total(server: InProcessServer) -> None:
    """The check can fail: the old ``cobra_workers_total`` gauge is what it flags."""
    bad = "# HELP cobra_workers_total Workers.\n# TYPE cobra_workers_total gauge\n"
    bad += "cobra_workers_total 2.0\n"
    checked = subprocess.run(
        [PROMTOOL, "check", "metrics"], input=bad, capture_output=True, text=True, timeout=60
    )
    assert "cobra_workers_total" in checked.stdout + checked.stderr


def test_process_metrics_and_build_info_are_exported(server: InProcessServer) -> None:
    names = {f.name for f in text_string_to_metric_families(_metrics(server))}
    assert {"process_cpu_seconds", "process_resident_memory_bytes", "cobra_build_info"} <= names
    assert {"cobra_workers", "cobra_workers_alive", "cobra_queued_work_seconds"} <= names
    # the parser drops a counter's _total from its family name: what is left is a gauge
    assert not [n for n in names if n.endswith("_total")]
    build = [line for line in _metrics(server).splitlines() if line.startswith("cobra_build_info")]
    assert len(build) == 1 and f'version="{__version__}"' in build[0]
    assert build[0].endswith(" 1.0")


def test_refusals_before_the_service_are_counted_401_413_422(server: InProcessServer) -> None:
    before = _metrics(server)
    url = f"{server.http_url}/v1/stability"
    assert httpx.post(url, json=SMALL, timeout=10).status_code == 401
    big = {**SMALL, "pad": "x" * 4096}
    assert httpx.post(url, json=big, headers=AUTH, timeout=10).status_code == 413
    assert httpx.post(url, json={"tower": 1}, headers=AUTH, timeout=10).status_code == 422
    bad_header = {**AUTH, "x-timeout-ms": "soon"}
    assert httpx.post(url, json=SMALL, headers=bad_header, timeout=10).status_code == 422
    after = _metrics(server)
    for reason, count in (
        ("unauthenticated", 1),
        ("payload_too_large", 1),
        ("invalid_argument", 2),
    ):
        assert _rejected(after, "rest", reason) - _rejected(before, "rest", reason) == count, reason


def test_grpc_refusals_are_counted_too(server: InProcessServer) -> None:
    before = _metrics(server)
    with grpc.insecure_channel(server.grpc_target) as channel:
        call = channel.unary_unary(
            f"/{SERVICE_NAME}/PredictStability",
            request_serializer=lambda m: m.SerializeToString(),
            response_deserializer=pb.StabilityResponse.FromString,
        )
        request = pb.StabilityRequest(tower=pb.Tower(blocks=[pb.Block(position=[0, 0, 0.0375])]))
        with pytest.raises(grpc.RpcError) as denied:
            call(request, timeout=10)
        assert denied.value.code() == grpc.StatusCode.UNAUTHENTICATED
        request.samples = 10**9
        with pytest.raises(grpc.RpcError) as invalid:
            call(request, timeout=10, metadata=tuple(AUTH.items()))
        assert invalid.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    after = _metrics(server)
    assert (
        _rejected(after, "grpc", "unauthenticated") - _rejected(before, "grpc", "unauthenticated")
        == 1
    )
    assert (
        _rejected(after, "grpc", "invalid_argument") - _rejected(before, "grpc", "invalid_argument")
        == 1
    )


def test_an_answered_request_records_how_far_its_prediction_missed(
    server: InProcessServer,
) -> None:
    def count(text: str) -> float:
        for family in text_string_to_metric_families(text):
            for sample in family.samples:
                if sample.name == "cobra_admission_prediction_ratio_count" and sample.labels == {
                    "method": "stability"
                }:
                    return sample.value
        return 0.0

    before = count(_metrics(server))
    body = {**SMALL, "seed": 77}
    httpx.post(f"{server.http_url}/v1/stability", json=body, headers=AUTH, timeout=60)
    text = _metrics(server)
    assert count(text) == before + 1
    names = {f.name for f in text_string_to_metric_families(text)}
    assert {"cobra_admitted_late", "cobra_jobs_dropped", "cobra_admission_slowdown"} <= names
