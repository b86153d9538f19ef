"""The transport seam: Client/AsyncClient over a mock transport (retries, deadlines, request
ids, the REST body), and each transport's one mapping of its library's exceptions."""

from __future__ import annotations

import asyncio
import doctest
import json
import subprocess
import sys
from typing import Any

import grpc
import httpx
import pytest

from cobra_ppm_client import (
    AsyncClient,
    AsyncMockTransport,
    Client,
    DeadlineExceeded,
    GrpcClient,
    HttpClient,
    InvalidArgument,
    MockTransport,
    NextBestActionResult,
    Overloaded,
    RetryPolicy,
    ServerError,
    StabilityRequest,
    StabilityResult,
    TransportError,
    Unavailable,
)
from cobra_ppm_client.errors import PayloadTooLarge, Unauthenticated
from cobra_ppm_client.transports import grpc as grpc_transport
from cobra_ppm_client.transports import mock
from cobra_ppm_client.transports.http import map_httpx_errors
from cobra_ppm_client.v1 import convert

TOWER = {"blocks": [{"position": [0.0, 0.0, 0.0375]}]}
ANSWER = {
    "p_stable": 0.5,
    "stable": True,
    "threshold": 0.5,
    "samples": 4,
    "ess": 4.0,
    "interval": [0.1, 0.9],
    "seed": 7,
    "elapsed_ms": 1.0,
}
FAST = RetryPolicy(max_attempts=3, initial_backoff=0.0, jitter=0.0)


def scripted(*steps: Any) -> Any:
    """A handler answering ``steps`` in order (an exception is raised)."""
    queue = list(steps)

    def handler(method: str, body: dict, deadline: float | None, request_id: str) -> dict:
        step = queue.pop(0)
        if isinstance(step, Exception):
            raise step
        return step

    return handler


def test_one_client_over_a_mock_transport_retries_with_one_request_id() -> None:
    transport = MockTransport(
        scripted(Overloaded("full", retry_after=0.0), Unavailable("x"), ANSWER)
    )
    with Client(transport, timeout=10.0, retry=FAST) as client:
        result = client.stability(TOWER, samples=4, seed=7)
    assert isinstance(result, StabilityResult) and result.p_stable == 0.5
    assert [a.method for a in transport.calls] == ["stability"] * 3
    assert len({a.request_id for a in transport.calls}) == 1
    assert transport.calls[0].body == {"tower": TOWER, "samples": 4, "seed": 7}
    deadlines = [a.deadline for a in transport.calls]
    assert all(d is not None and 0 < d <= 10.0 for d in deadlines)
    assert deadlines == sorted(deadlines, reverse=True)  # the deadline shrinks across retries
    assert transport.closed


def test_a_non_retryable_error_is_raised_after_one_attempt() -> None:
    transport = MockTransport(scripted(InvalidArgument("samples: too many", field="samples")))
    client = Client(transport, retry=FAST)
    with pytest.raises(InvalidArgument) as caught:
        client.stability(TOWER, samples=5000)
    assert caught.value.field == "samples" and len(transport.calls) == 1


def test_an_answer_off_the_contract_is_a_server_error() -> None:
    client = Client(MockTransport(scripted({"p_stable": 0.5})), retry=FAST)
    with pytest.raises(ServerError, match="does not match the contract"):
        client.stability(TOWER)


def test_send_takes_the_typed_requests_only() -> None:
    client = Client(MockTransport(scripted(ANSWER)))
    assert client.send(StabilityRequest(TOWER)).p_stable == 0.5  # type: ignore[union-attr]
    with pytest.raises(TypeError, match="StabilityRequest"):
        client.send({"tower": TOWER})  # type: ignore[arg-type]


def test_the_async_client_is_the_same_calls_awaited() -> None:
    action = {
        "action": {"x": 0.0, "y": 0.0, "p_stable": 0.9},
        "feasible": True,
        "best": {"x": 0.0, "y": 0.0, "p_stable": 0.9},
        "baseline": {"x": 0.0, "y": 0.0, "p_stable": 0.9},
        "candidates": [{"x": 0.0, "y": 0.0, "p_stable": 0.9}],
        "stable_set": [0],
        "samples": 4,
        "seed": 1,
        "elapsed_ms": 2.0,
    }
    transport = AsyncMockTransport(scripted(Unavailable("draining"), action, {"version": "x"}))

    async def run() -> tuple[Any, Any, bool]:
        async with AsyncClient(transport, retry=FAST) as client:
            choice = await client.next_best_action(TOWER, grid=(1, 1), seed=1)
            return choice, await client.info(), await client.ready()

    choice, info, ready = asyncio.run(run())
    assert isinstance(choice, NextBestActionResult) and choice.stable_set == (0,)
    assert info == {"version": "x"} and ready is True
    assert [a.method for a in transport.calls] == ["next_best_action", "next_best_action", "info"]
    assert transport.calls[0].body["grid"] == [1, 1]
    assert transport.closed


def test_the_named_clients_are_clients_over_their_transport() -> None:
    with HttpClient("http://127.0.0.1:1") as http, GrpcClient("127.0.0.1:1") as rpc:
        assert isinstance(http, Client) and isinstance(rpc, Client)
        assert type(http.transport).__name__ == "HttpTransport"
        assert type(rpc.transport).__name__ == "GrpcTransport"
        assert repr(http) == "HttpClient('http://127.0.0.1:1', timeout=30.0)"


@pytest.mark.parametrize(
    ("exc", "mapped", "connect"),
    [
        (httpx.ConnectError("refused"), TransportError, True),
        (httpx.ConnectTimeout("slow connect"), TransportError, True),
        (httpx.ReadTimeout("slow"), DeadlineExceeded, None),
        (httpx.RemoteProtocolError("garbled"), TransportError, False),
        (httpx.ReadError("reset"), TransportError, False),
    ],
)
def test_every_httpx_error_is_mapped_once(exc: Exception, mapped: type, connect: Any) -> None:
    with pytest.raises(mapped) as caught, map_httpx_errors("r-1"):
        raise exc
    assert caught.value.request_id == "r-1" and caught.value.__cause__ is exc
    if connect is not None:
        assert caught.value.connect is connect


class FakeRpcError(grpc.RpcError):
    def __init__(self, code: grpc.StatusCode, details: str, trailing: tuple = ()) -> None:
        self._code, self._details, self._trailing = code, details, trailing

    def code(self) -> grpc.StatusCode:
        return self._code

    def details(self) -> str:
        return self._details

    def trailing_metadata(self) -> tuple:
        return self._trailing


@pytest.mark.parametrize(
    ("code", "trailing", "mapped"),
    [
        (grpc.StatusCode.INVALID_ARGUMENT, (("cobra-field", "samples"),), InvalidArgument),
        (grpc.StatusCode.UNAUTHENTICATED, (), Unauthenticated),
        (grpc.StatusCode.RESOURCE_EXHAUSTED, (("retry-after", "2"),), Overloaded),
        (
            grpc.StatusCode.RESOURCE_EXHAUSTED,
            (("cobra-code", "payload_too_large"),),
            PayloadTooLarge,
        ),
        (grpc.StatusCode.UNAVAILABLE, (), Unavailable),
        (grpc.StatusCode.DEADLINE_EXCEEDED, (), DeadlineExceeded),
        (grpc.StatusCode.INTERNAL, (), ServerError),
    ],
)
def test_every_grpc_status_is_mapped_once(code: Any, trailing: tuple, mapped: type) -> None:
    with pytest.raises(mapped) as caught, grpc_transport.map_grpc_errors("r-2"):
        raise FakeRpcError(code, "why", trailing)
    assert caught.value.status == code.name and caught.value.message == "why"
    assert caught.value.request_id == "r-2"
    if mapped is InvalidArgument:
        assert caught.value.field == "samples"
    if mapped is Overloaded:
        assert caught.value.retry_after == 2.0


def test_the_grpc_transport_rejects_an_unknown_field_before_sending() -> None:
    with GrpcClient("127.0.0.1:1", retry=FAST) as client, pytest.raises(InvalidArgument) as caught:
        client.send(StabilityRequest({"blocks": [{"position": [0, 0, 1], "colour": "red"}]}))
    assert caught.value.field == "tower.blocks[0].colour"


@pytest.mark.parametrize("module", [convert, mock], ids=lambda m: m.__name__)
def test_docstring_examples_hold(module: Any) -> None:
    failures, tried = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0


def test_an_http_only_install_imports_without_grpcio() -> None:
    # grpc and protobuf made unimportable, as in a venv without the [grpc] extra
    code = (
        "import sys, json\n"
        "sys.modules['grpc'] = None; sys.modules['google.protobuf'] = None\n"
        "import cobra_ppm_client\n"
        "from cobra_ppm_client import HttpClient, AsyncHttpClient, Client\n"
        "HttpClient('http://127.0.0.1:1').close()\n"
        "try:\n    from cobra_ppm_client import GrpcClient\nexcept ImportError as e:\n"
        "    print(json.dumps(str(e)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert "pip install 'cobra-ppm-client[grpc]'" in json.loads(out.stdout)
