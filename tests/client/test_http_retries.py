"""Retries, deadlines and headers of the REST clients, with the network replaced by
``httpx.MockTransport`` (the server logic itself is exercised in ``test_live.py``)."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable, Iterator

import httpx
import pytest

from cobra_ppm_client import (
    AsyncHttpClient,
    DeadlineExceeded,
    HttpClient,
    InvalidArgument,
    Overloaded,
    PayloadTooLarge,
    RetryPolicy,
    ServerError,
    TransportError,
    Unauthenticated,
    Unavailable,
)

TOWER = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.01, 0.0, 0.1125]}]}
STABILITY_BODY = {
    "p_stable": 0.875,
    "stable": True,
    "threshold": 0.5,
    "samples": 8,
    "ess": 8.0,
    "interval": [0.53, 0.98],
    "seed": 3,
    "elapsed_ms": 12.5,
}
FAST = RetryPolicy(max_attempts=4, initial_backoff=0.01, max_backoff=0.02)


def error(status: int, code: str, message: str, **headers: str) -> httpx.Response:
    return httpx.Response(
        status, json={"error": {"code": code, "message": message}}, headers=headers
    )


def ok() -> httpx.Response:
    return httpx.Response(200, json=STABILITY_BODY)


class Script:
    """A mock server answering a fixed sequence of responses, recording each request."""

    def __init__(self, responses: list[httpx.Response]) -> None:
        self._responses: Iterator[httpx.Response] = iter(responses)
        self.requests: list[httpx.Request] = []
        self.times: list[float] = []

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(request)
        self.times.append(time.monotonic())
        return next(self._responses)


def sync_client(script: Callable[[httpx.Request], httpx.Response], **kwargs: object) -> HttpClient:
    kwargs.setdefault("retry", FAST)
    return HttpClient("http://cobra.test", transport=httpx.MockTransport(script), **kwargs)  # type: ignore[arg-type]


def test_429_then_200_is_retried_and_returns_the_answer() -> None:
    script = Script([error(429, "overloaded", "queue full", **{"Retry-After": "0"}), ok()])
    with sync_client(script) as client:
        result = client.stability(TOWER, samples=8, seed=3)
    assert result.p_stable == 0.875
    assert result.interval == (0.53, 0.98)
    assert len(script.requests) == 2
    assert json.loads(script.requests[1].content) == {"tower": TOWER, "samples": 8, "seed": 3}


def test_retry_after_is_honoured_as_the_minimum_wait() -> None:
    script = Script([error(429, "overloaded", "queue full", **{"Retry-After": "0.3"}), ok()])
    with sync_client(script) as client:
        client.stability(TOWER)
    waited = script.times[1] - script.times[0]
    assert 0.3 <= waited < 1.0


def test_503_then_200_is_retried() -> None:
    script = Script([error(503, "not_ready", "starting"), ok()])
    with sync_client(script) as client:
        assert client.stability(TOWER).samples == 8
    assert len(script.requests) == 2


def test_the_same_request_id_is_sent_on_every_attempt() -> None:
    script = Script([error(503, "not_ready", "starting"), error(429, "overloaded", "full"), ok()])
    with sync_client(script) as client:
        client.stability(TOWER, request_id="robot-7-42")
    assert [r.headers["x-request-id"] for r in script.requests] == ["robot-7-42"] * 3


def test_retries_stop_after_max_attempts_with_the_last_error() -> None:
    script = Script([error(429, "overloaded", "queue full", **{"Retry-After": "0"})] * 3)
    with (
        sync_client(script, retry=RetryPolicy(max_attempts=3, initial_backoff=0.0)) as client,
        pytest.raises(Overloaded) as caught,
    ):
        client.stability(TOWER)
    assert len(script.requests) == 3
    assert caught.value.message == "queue full"
    assert caught.value.retry_after == 0.0
    assert caught.value.status == 429


def test_a_retry_after_beyond_the_policy_maximum_is_not_waited_for() -> None:
    script = Script([error(429, "overloaded", "queue full", **{"Retry-After": "120"}), ok()])
    start = time.monotonic()
    with sync_client(script) as client, pytest.raises(Overloaded):
        client.stability(TOWER)
    assert len(script.requests) == 1
    assert time.monotonic() - start < 5.0  # not the 120 s


def test_no_retry_policy_raises_the_first_rejection() -> None:
    script = Script([error(429, "overloaded", "queue full"), ok()])
    with sync_client(script, retry=RetryPolicy.none()) as client, pytest.raises(Overloaded):
        client.stability(TOWER)
    assert len(script.requests) == 1


def test_validation_error_is_not_retried_and_names_the_field() -> None:
    body = {
        "error": {
            "code": "invalid_argument",
            "message": "samples: must be >= 1",
            "field": "samples",
        }
    }
    script = Script([httpx.Response(422, json=body), ok()])
    with sync_client(script) as client, pytest.raises(InvalidArgument) as caught:
        client.stability(TOWER, samples=0)
    assert len(script.requests) == 1
    assert caught.value.field == "samples"
    assert caught.value.message == "samples: must be >= 1"
    assert caught.value.code == "invalid_argument"
    assert str(caught.value) == "invalid_argument: samples: must be >= 1"


@pytest.mark.parametrize(
    ("status", "code", "cls"),
    [
        (401, "unauthenticated", Unauthenticated),
        (413, "payload_too_large", PayloadTooLarge),
        (504, "deadline_exceeded", DeadlineExceeded),
        (500, "internal", ServerError),
        (404, "not_found", ServerError),
    ],
)
def test_each_error_status_maps_to_its_exception(status: int, code: str, cls: type) -> None:
    script = Script([error(status, code, f"the {code} message"), ok()])
    with sync_client(script) as client, pytest.raises(cls) as caught:
        client.stability(TOWER)
    assert caught.value.message == f"the {code} message"
    assert caught.value.code == code
    assert len(script.requests) == 1


def test_an_error_without_the_json_body_keeps_the_text() -> None:
    script = Script([httpx.Response(502, text="Bad Gateway from the proxy")])
    with sync_client(script) as client, pytest.raises(ServerError) as caught:
        client.stability(TOWER)
    assert caught.value.message == "Bad Gateway from the proxy"
    assert caught.value.status == 502


def test_a_success_that_breaks_the_contract_is_a_server_error() -> None:
    script = Script([httpx.Response(200, json={"p_stable": 0.5})])
    with sync_client(script) as client, pytest.raises(ServerError, match="contract"):
        client.stability(TOWER)


def test_deadline_and_auth_headers_are_sent() -> None:
    script = Script([ok()])
    with sync_client(script, api_key="s3cret", timeout=2.5) as client:
        client.stability(TOWER)
    headers = script.requests[0].headers
    assert headers["authorization"] == "Bearer s3cret"
    assert 2400 <= int(headers["x-timeout-ms"]) <= 2500
    assert len(headers["x-request-id"]) == 32


def test_per_call_timeout_overrides_and_shrinks_across_retries() -> None:
    script = Script([error(503, "not_ready", "starting", **{"Retry-After": "0.2"}), ok()])
    with sync_client(script, timeout=30.0) as client:
        client.stability(TOWER, timeout=1.0)
    first, second = (int(r.headers["x-timeout-ms"]) for r in script.requests)
    assert 900 <= first <= 1000
    assert first - second >= 200  # the wait came out of the same deadline


def test_no_retry_starts_after_the_deadline() -> None:
    script = Script([error(503, "not_ready", "starting", **{"Retry-After": "2"}), ok()])
    with sync_client(script) as client, pytest.raises(Unavailable):
        client.stability(TOWER, timeout=0.5)
    assert len(script.requests) == 1


def test_refused_connection_is_retried_then_raised_as_transport_error() -> None:
    calls: list[httpx.Request] = []

    def refuse(request: httpx.Request) -> httpx.Response:
        calls.append(request)
        raise httpx.ConnectError("connection refused", request=request)

    with sync_client(refuse) as client, pytest.raises(TransportError) as caught:
        client.stability(TOWER)
    assert caught.value.connect is True
    assert len(calls) == FAST.max_attempts


def test_read_timeout_is_a_deadline_exceeded_and_not_retried() -> None:
    calls: list[httpx.Request] = []

    def slow(request: httpx.Request) -> httpx.Response:
        calls.append(request)
        raise httpx.ReadTimeout("timed out", request=request)

    with sync_client(slow) as client, pytest.raises(DeadlineExceeded):
        client.stability(TOWER)
    assert len(calls) == 1


def test_next_best_action_body_and_result() -> None:
    action = {"x": 0.01, "y": -0.02, "p_stable": 0.9}
    answer = {
        "action": action,
        "feasible": True,
        "best": action,
        "baseline": {"x": 0.0, "y": 0.0, "p_stable": 0.7},
        "candidates": [action, {"x": 0.02, "y": 0.0, "p_stable": 0.4}],
        "stable_set": [0],
        "samples": 8,
        "seed": 11,
        "elapsed_ms": 40.0,
    }
    script = Script([httpx.Response(200, json=answer)])
    with sync_client(script) as client:
        result = client.next_best_action(
            TOWER, block={"mass": 0.2}, grid=(3, 3), samples=8, seed=11, tau_stable=0.7
        )
    assert json.loads(script.requests[0].content) == {
        "tower": TOWER,
        "block": {"mass": 0.2},
        "grid": [3, 3],
        "samples": 8,
        "seed": 11,
        "tau_stable": 0.7,
    }
    assert script.requests[0].url.path == "/v1/next-best-action"
    assert result.action.x == 0.01 and result.action.p_stable == 0.9
    assert result.candidates[1].p_stable == 0.4
    assert result.stable_set == (0,)
    assert result.to_dict() == answer


def test_async_client_retries_429_then_200_honouring_retry_after() -> None:
    script = Script([error(429, "overloaded", "queue full", **{"Retry-After": "0.2"}), ok()])

    async def run() -> float:
        async with AsyncHttpClient(
            "http://cobra.test", transport=httpx.MockTransport(script), retry=FAST
        ) as client:
            result = await client.stability(TOWER, seed=3)
            return result.p_stable

    assert asyncio.run(run()) == 0.875
    assert len(script.requests) == 2
    assert script.times[1] - script.times[0] >= 0.2


def test_async_client_validation_error_names_the_field() -> None:
    body = {
        "error": {
            "code": "invalid_argument",
            "message": "grid[0]: must be from 1 to 15",
            "field": "grid[0]",
        }
    }
    script = Script([httpx.Response(422, json=body)])

    async def run() -> None:
        async with AsyncHttpClient(
            "http://cobra.test", transport=httpx.MockTransport(script), retry=FAST
        ) as client:
            await client.next_best_action(TOWER, grid=(0, 3))

    with pytest.raises(InvalidArgument) as caught:
        asyncio.run(run())
    assert caught.value.field == "grid[0]"


def test_close_is_safe_twice() -> None:
    client = sync_client(Script([]))
    client.close()
    client.close()


def test_ready_reflects_the_readyz_status_whatever_the_body() -> None:
    script = Script([httpx.Response(200, text="ready"), httpx.Response(503, json={})])
    with sync_client(script) as client:
        assert client.ready() is True
        assert client.ready() is False
    assert [r.url.path for r in script.requests] == ["/readyz", "/readyz"]
