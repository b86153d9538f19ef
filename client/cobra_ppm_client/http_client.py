"""REST clients over httpx: :class:`HttpClient` (blocking) and :class:`AsyncHttpClient`.

Example (with a server on the default port; start one with ``cobra-ppm serve``)::

    from cobra_ppm_client import HttpClient

    with HttpClient("http://127.0.0.1:8000", timeout=60.0) as client:
        result = client.stability(
            {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0.01, 0, 0.1125]}]},
            samples=50,
            seed=1,
        )
        print(result.p_stable, result.stable, result.interval)

        choice = client.next_best_action(
            {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0.02, 0, 0.1125]}]},
            grid=(3, 3),
            samples=20,
            seed=1,
        )
        print(choice.action.x, choice.action.y, choice.action.p_stable, choice.feasible)

Each call has a deadline (the client's ``timeout``, or the call's own), sent to the
server as ``x-timeout-ms`` so it stops work the caller no longer waits for; a
429 or 503 answer, or a refused connection, is retried per the :class:`RetryPolicy`
(``Retry-After`` honoured). Errors are the classes of :mod:`cobra_ppm_client.errors`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

import httpx

from cobra_ppm_client._call import (
    async_call_with_retries,
    auth_value,
    call_with_retries,
    new_request_id,
    timeout_ms,
)
from cobra_ppm_client.errors import (
    CobraClientError,
    DeadlineExceeded,
    ServerError,
    TransportError,
    error_from_http,
)
from cobra_ppm_client.models import (
    BlockLike,
    NextBestActionRequest,
    NextBestActionResult,
    NoiseLike,
    PriorLike,
    StabilityRequest,
    StabilityResult,
    TowerLike,
)
from cobra_ppm_client.retry import RetryPolicy

T = TypeVar("T", StabilityResult, NextBestActionResult)

STABILITY_PATH = "/v1/stability"
NEXT_BEST_ACTION_PATH = "/v1/next-best-action"
# How long past the call's deadline the socket waits, so that the server's own 504
# (which names the deadline) arrives instead of a bare client-side timeout.
READ_GRACE_SECONDS = 1.0
CONNECT_TIMEOUT_SECONDS = 5.0


class _HttpBase:
    """Configuration and the parts of a call that do no I/O."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout: float | None = 30.0,
        retry: RetryPolicy | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self.timeout = timeout
        self.retry = retry if retry is not None else RetryPolicy()
        self._headers = {"accept": "application/json", **(headers or {})}
        if api_key is not None:
            self._headers["authorization"] = auth_value(api_key)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.base_url!r}, timeout={self.timeout!r})"

    def _request_headers(self, remaining: float | None, request_id: str) -> dict[str, str]:
        headers = {**self._headers, "x-request-id": request_id}
        if remaining is not None:
            headers["x-timeout-ms"] = timeout_ms(remaining)
        return headers

    @staticmethod
    def _httpx_timeout(remaining: float | None) -> httpx.Timeout:
        if remaining is None:
            return httpx.Timeout(None, connect=CONNECT_TIMEOUT_SECONDS)
        return httpx.Timeout(
            remaining + READ_GRACE_SECONDS, connect=min(remaining, CONNECT_TIMEOUT_SECONDS)
        )

    @staticmethod
    def _answer(response: httpx.Response, request_id: str) -> Any:
        """The JSON of a 2xx response, or the mapped exception for any other."""
        try:
            body = response.json()
        except (json.JSONDecodeError, UnicodeDecodeError):
            body = None
        if response.is_success:
            if body is None:
                raise ServerError(
                    "the server answered with a body that is not JSON",
                    status=response.status_code,
                    request_id=request_id,
                )
            return body
        raise error_from_http(
            response.status_code,
            body,
            text=response.text,
            retry_after=response.headers.get("retry-after"),
            request_id=request_id,
        )

    @staticmethod
    def _mapped(exc: httpx.HTTPError, request_id: str) -> CobraClientError:
        """A transport exception of httpx as the client's own."""
        if isinstance(exc, httpx.ConnectError | httpx.ConnectTimeout):
            return TransportError(f"cannot connect: {exc}", connect=True, request_id=request_id)
        if isinstance(exc, httpx.TimeoutException):
            return DeadlineExceeded(f"no answer in time: {exc}", request_id=request_id)
        return TransportError(f"{type(exc).__name__}: {exc}", request_id=request_id)

    @staticmethod
    def _parse(cls: type[T], body: Any, request_id: str) -> T:
        try:
            return cls.from_dict(body)
        except (KeyError, TypeError, ValueError) as exc:
            raise ServerError(
                f"the server's answer does not match the contract: {exc!r}", request_id=request_id
            ) from exc


class HttpClient(_HttpBase):
    """Blocking REST client. Thread-safe; reuse one instance (it keeps connections open).

    ``transport`` is an httpx transport to use instead of the network (tests pass
    ``httpx.MockTransport``).
    """

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout: float | None = 30.0,
        retry: RetryPolicy | None = None,
        headers: Mapping[str, str] | None = None,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, api_key=api_key, timeout=timeout, retry=retry, headers=headers)
        self._http = httpx.Client(base_url=self.base_url, transport=transport)

    def __enter__(self) -> HttpClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connections; safe to call twice."""
        self._http.close()

    def stability(
        self,
        tower: TowerLike | None = None,
        *,
        observations: Sequence[TowerLike] | None = None,
        prior: Sequence[PriorLike] | None = None,
        noise: NoiseLike | None = None,
        samples: int | None = None,
        seed: int | None = None,
        threshold: float | None = None,
        return_samples: bool | None = None,
        timeout: float | None = None,
        request_id: str | None = None,
    ) -> StabilityResult:
        """P(tower really stands | perceived tower): ``POST /v1/stability``."""
        request = StabilityRequest(
            tower,
            noise,
            samples,
            seed,
            threshold,
            return_samples,
            observations=observations,
            prior=prior,
        )
        return self.send(request, timeout=timeout, request_id=request_id)  # type: ignore[return-value]

    def next_best_action(
        self,
        tower: TowerLike | None = None,
        *,
        observations: Sequence[TowerLike] | None = None,
        prior: Sequence[PriorLike] | None = None,
        block: BlockLike | None = None,
        noise: NoiseLike | None = None,
        grid: tuple[int, int] | None = None,
        samples: int | None = None,
        seed: int | None = None,
        tau_stable: float | None = None,
        tau_cluster: float | None = None,
        timeout: float | None = None,
        request_id: str | None = None,
    ) -> NextBestActionResult:
        """Where to place the next block: ``POST /v1/next-best-action``."""
        request = NextBestActionRequest(
            tower,
            block,
            noise,
            grid,
            samples,
            seed,
            tau_stable,
            tau_cluster,
            observations=observations,
            prior=prior,
        )
        return self.send(request, timeout=timeout, request_id=request_id)  # type: ignore[return-value]

    def send(
        self,
        request: StabilityRequest | NextBestActionRequest,
        *,
        timeout: float | None = None,
        request_id: str | None = None,
    ) -> StabilityResult | NextBestActionResult:
        """Send a prepared request (e.g. ``StabilityRequest.from_dict(body)``)."""
        if isinstance(request, StabilityRequest):
            return self._post(
                STABILITY_PATH, request.to_dict(), StabilityResult, timeout, request_id
            )
        return self._post(
            NEXT_BEST_ACTION_PATH, request.to_dict(), NextBestActionResult, timeout, request_id
        )

    def info(self, *, timeout: float | None = None) -> dict[str, Any]:
        """``GET /v1/info``: versions, defaults, limits."""
        body = call_with_retries(
            lambda remaining, rid: self._once("GET", "/v1/info", None, remaining, rid),
            timeout=timeout or self.timeout,
            retry=self.retry,
        )
        return dict(body)

    def ready(self, *, timeout: float = 5.0) -> bool:
        """True when ``GET /readyz`` answers 200 (workers up, not draining)."""
        try:
            response = self._http.get(
                "/readyz",
                headers=self._request_headers(timeout, new_request_id()),
                timeout=timeout,
            )
        except httpx.HTTPError:
            return False
        return response.status_code == 200

    def _post(
        self,
        path: str,
        body: dict[str, Any],
        cls: type[T],
        timeout: float | None,
        request_id: str | None,
    ) -> T:
        def attempt(remaining: float | None, rid: str) -> T:
            return self._parse(cls, self._once("POST", path, body, remaining, rid), rid)

        return call_with_retries(
            attempt,
            timeout=timeout if timeout is not None else self.timeout,
            retry=self.retry,
            request_id=request_id,
        )

    def _once(
        self,
        method: str,
        path: str,
        body: dict[str, Any] | None,
        remaining: float | None,
        request_id: str,
    ) -> Any:
        try:
            response = self._http.request(
                method,
                path,
                json=body,
                headers=self._request_headers(remaining, request_id),
                timeout=self._httpx_timeout(remaining),
            )
        except httpx.HTTPError as exc:
            raise self._mapped(exc, request_id) from exc
        return self._answer(response, request_id)


class AsyncHttpClient(_HttpBase):
    """Asynchronous REST client (``httpx.AsyncClient``); the same methods, awaited.

    Example::

        import asyncio
        from cobra_ppm_client import AsyncHttpClient

        async def main() -> None:
            async with AsyncHttpClient("http://127.0.0.1:8000") as client:
                result = await client.stability({"blocks": [{"position": [0, 0, 0.0375]}]})
                print(result.p_stable)

        asyncio.run(main())
    """

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout: float | None = 30.0,
        retry: RetryPolicy | None = None,
        headers: Mapping[str, str] | None = None,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        super().__init__(base_url, api_key=api_key, timeout=timeout, retry=retry, headers=headers)
        self._http = httpx.AsyncClient(base_url=self.base_url, transport=transport)

    async def __aenter__(self) -> AsyncHttpClient:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the connections; safe to call twice."""
        await self._http.aclose()

    async def stability(
        self,
        tower: TowerLike | None = None,
        *,
        observations: Sequence[TowerLike] | None = None,
        prior: Sequence[PriorLike] | None = None,
        noise: NoiseLike | None = None,
        samples: int | None = None,
        seed: int | None = None,
        threshold: float | None = None,
        return_samples: bool | None = None,
        timeout: float | None = None,
        request_id: str | None = None,
    ) -> StabilityResult:
        """P(tower really stands | perceived tower): ``POST /v1/stability``."""
        request = StabilityRequest(
            tower,
            noise,
            samples,
            seed,
            threshold,
            return_samples,
            observations=observations,
            prior=prior,
        )
        return await self.send(request, timeout=timeout, request_id=request_id)  # type: ignore[return-value]

    async def next_best_action(
        self,
        tower: TowerLike | None = None,
        *,
        observations: Sequence[TowerLike] | None = None,
        prior: Sequence[PriorLike] | None = None,
        block: BlockLike | None = None,
        noise: NoiseLike | None = None,
        grid: tuple[int, int] | None = None,
        samples: int | None = None,
        seed: int | None = None,
        tau_stable: float | None = None,
        tau_cluster: float | None = None,
        timeout: float | None = None,
        request_id: str | None = None,
    ) -> NextBestActionResult:
        """Where to place the next block: ``POST /v1/next-best-action``."""
        request = NextBestActionRequest(
            tower,
            block,
            noise,
            grid,
            samples,
            seed,
            tau_stable,
            tau_cluster,
            observations=observations,
            prior=prior,
        )
        return await self.send(request, timeout=timeout, request_id=request_id)  # type: ignore[return-value]

    async def send(
        self,
        request: StabilityRequest | NextBestActionRequest,
        *,
        timeout: float | None = None,
        request_id: str | None = None,
    ) -> StabilityResult | NextBestActionResult:
        """Send a prepared request (e.g. ``NextBestActionRequest.from_dict(body)``)."""
        if isinstance(request, StabilityRequest):
            return await self._post(
                STABILITY_PATH, request.to_dict(), StabilityResult, timeout, request_id
            )
        return await self._post(
            NEXT_BEST_ACTION_PATH, request.to_dict(), NextBestActionResult, timeout, request_id
        )

    async def info(self, *, timeout: float | None = None) -> dict[str, Any]:
        """``GET /v1/info``: versions, defaults, limits."""

        async def attempt(remaining: float | None, rid: str) -> Any:
            return await self._once("GET", "/v1/info", None, remaining, rid)

        body = await async_call_with_retries(
            attempt, timeout=timeout or self.timeout, retry=self.retry
        )
        return dict(body)

    async def ready(self, *, timeout: float = 5.0) -> bool:
        """True when ``GET /readyz`` answers 200 (workers up, not draining)."""
        try:
            response = await self._http.get(
                "/readyz",
                headers=self._request_headers(timeout, new_request_id()),
                timeout=timeout,
            )
        except httpx.HTTPError:
            return False
        return response.status_code == 200

    async def _post(
        self,
        path: str,
        body: dict[str, Any],
        cls: type[T],
        timeout: float | None,
        request_id: str | None,
    ) -> T:
        async def attempt(remaining: float | None, rid: str) -> T:
            return self._parse(cls, await self._once("POST", path, body, remaining, rid), rid)

        return await async_call_with_retries(
            attempt,
            timeout=timeout if timeout is not None else self.timeout,
            retry=self.retry,
            request_id=request_id,
        )

    async def _once(
        self,
        method: str,
        path: str,
        body: dict[str, Any] | None,
        remaining: float | None,
        request_id: str,
    ) -> Any:
        try:
            response = await self._http.request(
                method,
                path,
                json=body,
                headers=self._request_headers(remaining, request_id),
                timeout=self._httpx_timeout(remaining),
            )
        except httpx.HTTPError as exc:
            raise self._mapped(exc, request_id) from exc
        return self._answer(response, request_id)
