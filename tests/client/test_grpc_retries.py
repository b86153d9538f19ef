"""Retries, deadlines, metadata and status mapping of the gRPC clients, against a real
in-process gRPC server whose servicer answers a scripted sequence (so the transport
is real; only the COBRA-PPM computation is replaced)."""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import Iterator
from concurrent import futures
from typing import Any

import grpc
import pytest

from cobra_ppm_client import (
    AsyncGrpcClient,
    DeadlineExceeded,
    GrpcClient,
    InvalidArgument,
    PayloadTooLarge,
    RetryPolicy,
    ServerError,
    Unauthenticated,
    Unavailable,
)
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1 import cobra_ppm_pb2_grpc as pb_grpc

TOWER = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.01, 0.0, 0.1125]}]}
FAST = RetryPolicy(max_attempts=4, initial_backoff=0.01, max_backoff=0.02)
OK = pb.StabilityResponse(
    p_stable=0.75,
    stable=True,
    threshold=0.5,
    samples=8,
    ess=7.5,
    interval=[0.4, 0.93],
    seed=3,
    elapsed_ms=9.0,
)
Step = pb.StabilityResponse | tuple[grpc.StatusCode, str, dict[str, str]] | float


class ScriptedServicer(pb_grpc.CobraPPMServicer):
    """Answers each call with the next step: a response, an error status, or a delay (s)."""

    def __init__(self) -> None:
        self.steps: list[Step] = []
        self.calls: list[tuple[float, pb.StabilityRequest, dict[str, str], float | None]] = []

    def PredictStability(self, request: pb.StabilityRequest, context: Any) -> Any:
        metadata = dict(context.invocation_metadata())
        self.calls.append((time.monotonic(), request, metadata, context.time_remaining()))
        step = self.steps.pop(0)
        if isinstance(step, float):
            time.sleep(step)
            return OK
        if isinstance(step, tuple):
            code, message, trailing = step
            context.set_trailing_metadata(tuple(trailing.items()))
            context.abort(code, message)
        return step


@pytest.fixture(scope="module")
def fake() -> Iterator[tuple[ScriptedServicer, str]]:
    servicer = ScriptedServicer()
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4))
    pb_grpc.add_CobraPPMServicer_to_server(servicer, server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    yield servicer, f"127.0.0.1:{port}"
    server.stop(0)


@pytest.fixture
def servicer(fake: tuple[ScriptedServicer, str]) -> ScriptedServicer:
    fake[0].steps.clear()
    fake[0].calls.clear()
    return fake[0]


@pytest.fixture
def target(fake: tuple[ScriptedServicer, str]) -> str:
    return fake[1]


def test_resource_exhausted_then_ok_is_retried_honouring_retry_after(
    servicer: ScriptedServicer, target: str
) -> None:
    servicer.steps = [
        (
            grpc.StatusCode.RESOURCE_EXHAUSTED,
            "queue full",
            {"cobra-code": "overloaded", "retry-after": "0.25"},
        ),
        OK,
    ]
    with GrpcClient(target, retry=FAST) as client:
        result = client.stability(TOWER, samples=8, seed=3)
    assert result.p_stable == 0.75
    assert result.interval == (0.4, 0.93)
    assert len(servicer.calls) == 2
    assert servicer.calls[1][0] - servicer.calls[0][0] >= 0.25
    assert servicer.calls[1][1].seed == 3
    assert list(servicer.calls[1][1].tower.blocks[1].position) == [0.01, 0.0, 0.1125]


def test_unavailable_then_ok_is_retried_with_the_same_request_id(
    servicer: ScriptedServicer, target: str
) -> None:
    servicer.steps = [(grpc.StatusCode.UNAVAILABLE, "draining", {}), OK]
    with GrpcClient(target, retry=FAST, api_key="k3y") as client:
        client.stability(TOWER, request_id="rid-1")
    assert [c[2]["x-request-id"] for c in servicer.calls] == ["rid-1", "rid-1"]
    assert servicer.calls[0][2]["authorization"] == "Bearer k3y"


def test_invalid_argument_names_the_field_from_trailing_metadata(
    servicer: ScriptedServicer, target: str
) -> None:
    servicer.steps = [
        (
            grpc.StatusCode.INVALID_ARGUMENT,
            "samples: must be from 1 to 1000",
            {"cobra-field": "samples", "cobra-code": "invalid_argument"},
        ),
        OK,
    ]
    with GrpcClient(target, retry=FAST) as client, pytest.raises(InvalidArgument) as caught:
        client.stability(TOWER, samples=0)
    assert caught.value.field == "samples"
    assert caught.value.message == "samples: must be from 1 to 1000"
    assert caught.value.status == "INVALID_ARGUMENT"
    assert len(servicer.calls) == 1


@pytest.mark.parametrize(
    ("code", "metadata", "cls"),
    [
        (grpc.StatusCode.UNAUTHENTICATED, {}, Unauthenticated),
        (grpc.StatusCode.RESOURCE_EXHAUSTED, {"cobra-code": "payload_too_large"}, PayloadTooLarge),
        (grpc.StatusCode.DEADLINE_EXCEEDED, {}, DeadlineExceeded),
        (grpc.StatusCode.INTERNAL, {}, ServerError),
    ],
)
def test_each_status_maps_to_its_exception(
    servicer: ScriptedServicer,
    target: str,
    code: grpc.StatusCode,
    metadata: dict[str, str],
    cls: type,
) -> None:
    servicer.steps = [(code, f"{code.name} message", metadata), OK]
    with GrpcClient(target, retry=FAST) as client, pytest.raises(cls) as caught:
        client.stability(TOWER)
    assert caught.value.message == f"{code.name} message"
    assert len(servicer.calls) == 1


def test_retries_are_exhausted_with_the_last_status(
    servicer: ScriptedServicer, target: str
) -> None:
    servicer.steps = [(grpc.StatusCode.UNAVAILABLE, "not ready", {})] * 2
    policy = RetryPolicy(max_attempts=2, initial_backoff=0.0)
    with GrpcClient(target, retry=policy) as client, pytest.raises(Unavailable) as caught:
        client.stability(TOWER)
    assert caught.value.message == "not ready"
    assert len(servicer.calls) == 2


def test_the_call_timeout_is_the_grpc_deadline(servicer: ScriptedServicer, target: str) -> None:
    servicer.steps = [OK]
    with GrpcClient(target, timeout=30.0) as client:
        client.stability(TOWER, timeout=2.0)
    remaining = servicer.calls[0][3]
    # the per-call 2 s, not the client's 30 s default; gRPC rounds the grpc-timeout
    # header up to a few digits, so the server may see a few milliseconds more
    assert remaining is not None and 1.5 < remaining <= 2.05


def test_a_slow_answer_past_the_deadline_raises_deadline_exceeded(
    servicer: ScriptedServicer, target: str
) -> None:
    servicer.steps = [0.5]
    start = time.monotonic()
    with GrpcClient(target, retry=FAST) as client, pytest.raises(DeadlineExceeded):
        client.stability(TOWER, timeout=0.1)
    assert time.monotonic() - start < 0.45


def test_unknown_request_field_fails_before_sending(
    servicer: ScriptedServicer, target: str
) -> None:
    with GrpcClient(target) as client, pytest.raises(InvalidArgument) as caught:
        client.stability({"blocks": [{"position": [0, 0, 0.0375], "colour": "red"}]})
    assert caught.value.field == "tower.blocks[0].colour"
    assert servicer.calls == []


def test_refused_connection_is_unavailable_after_retries() -> None:
    with socket.socket() as sock:  # bound, then released: nobody listens on it
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with GrpcClient(f"127.0.0.1:{port}", retry=FAST) as client, pytest.raises(Unavailable):
        client.stability(TOWER, timeout=5.0)


def test_async_client_retries_then_answers(servicer: ScriptedServicer, target: str) -> None:
    servicer.steps = [
        (grpc.StatusCode.RESOURCE_EXHAUSTED, "queue full", {"retry-after": "0.2"}),
        OK,
    ]

    async def run() -> float:
        async with AsyncGrpcClient(target, retry=FAST) as client:
            return (await client.stability(TOWER, seed=3)).p_stable

    assert asyncio.run(run()) == 0.75
    assert len(servicer.calls) == 2
    assert servicer.calls[1][0] - servicer.calls[0][0] >= 0.2


def test_async_client_invalid_argument_names_the_field(
    servicer: ScriptedServicer, target: str
) -> None:
    servicer.steps = [
        (grpc.StatusCode.INVALID_ARGUMENT, "seed: must be below 2^63", {"cobra-field": "seed"})
    ]

    async def run() -> None:
        async with AsyncGrpcClient(target, retry=FAST) as client:
            await client.stability(TOWER, seed=2**63)

    with pytest.raises(InvalidArgument) as caught:
        asyncio.run(run())
    assert caught.value.field == "seed"
