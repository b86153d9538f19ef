"""REST over httpx: :class:`HttpTransport` (blocking) and :class:`AsyncHttpTransport`.

One attempt is one HTTP request: the call's deadline goes to the server as
``x-timeout-ms`` (so it stops work nobody waits for) and bounds the socket, the
API key as ``authorization: Bearer KEY``, the request id as ``x-request-id``. A
non-2xx answer becomes the exception of its SPEC §6 error body; httpx's own
exceptions are mapped in :func:`map_httpx_errors`, the one place that knows them.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from typing import Any, Dict, Iterator, Mapping, NamedTuple, Optional

import httpx

from cobra_ppm_client._call import auth_value, new_request_id, timeout_ms
from cobra_ppm_client.errors import DeadlineExceeded, ServerError, TransportError, error_from_http
from cobra_ppm_client.transports.base import COUNTERFACTUAL, INFO, NEXT_BEST_ACTION, STABILITY

ROUTES = {
    STABILITY: ("POST", "/v1/stability"),
    NEXT_BEST_ACTION: ("POST", "/v1/next-best-action"),
    COUNTERFACTUAL: ("POST", "/v1/counterfactual"),
    INFO: ("GET", "/v1/info"),
}
READY_PATH = "/readyz"
# How long past the call's deadline the socket waits, so that the server's own 504
# (which names the deadline) arrives instead of a bare client-side timeout.
READ_GRACE_SECONDS = 1.0
CONNECT_TIMEOUT_SECONDS = 5.0


@contextmanager
def map_httpx_errors(request_id: str) -> Iterator[None]:
    """httpx's exceptions as the client's: the one translation of this transport."""
    try:
        yield
    except (httpx.ConnectError, httpx.ConnectTimeout) as exc:
        raise TransportError(f"cannot connect: {exc}", connect=True, request_id=request_id) from exc
    except httpx.TimeoutException as exc:
        raise DeadlineExceeded(f"no answer in time: {exc}", request_id=request_id) from exc
    except httpx.HTTPError as exc:
        raise TransportError(f"{type(exc).__name__}: {exc}", request_id=request_id) from exc


class _Request(NamedTuple):
    method: str
    path: str
    body: Optional[Dict[str, Any]]
    headers: Dict[str, str]
    timeout: httpx.Timeout


class _HttpBase:
    """Configuration, and the parts of an attempt that do no I/O."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: Optional[str] = None,
        headers: Optional[Mapping[str, str]] = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self._headers = {"accept": "application/json", **(headers or {})}
        if api_key is not None:
            self._headers["authorization"] = auth_value(api_key)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.base_url!r})"

    def _headers_for(self, deadline: Optional[float], request_id: str) -> Dict[str, str]:
        headers = {**self._headers, "x-request-id": request_id}
        if deadline is not None:
            headers["x-timeout-ms"] = timeout_ms(deadline)
        return headers

    def _request(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> _Request:
        if method not in ROUTES:
            raise ValueError(f"unknown method {method!r}; expected one of {sorted(ROUTES)}")
        verb, path = ROUTES[method]
        if deadline is None:
            timeout = httpx.Timeout(None, connect=CONNECT_TIMEOUT_SECONDS)
        else:
            timeout = httpx.Timeout(
                deadline + READ_GRACE_SECONDS, connect=min(deadline, CONNECT_TIMEOUT_SECONDS)
            )
        return _Request(
            verb,
            path,
            dict(body) if verb == "POST" else None,
            self._headers_for(deadline, request_id),
            timeout,
        )

    @staticmethod
    def _answer(response: httpx.Response, request_id: str) -> Dict[str, Any]:
        """The JSON object of a 2xx response, or the mapped exception for any other."""
        try:
            body = response.json()
        except (json.JSONDecodeError, UnicodeDecodeError):
            body = None
        if response.is_success:
            if not isinstance(body, dict):
                raise ServerError(
                    "the server answered with a body that is not a JSON object",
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


class HttpTransport(_HttpBase):
    """Blocking REST transport over one ``httpx.Client`` (keeps connections open; thread-safe).

    ``transport`` is an httpx transport to use instead of the network (tests pass
    ``httpx.MockTransport``).
    """

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: Optional[str] = None,
        headers: Optional[Mapping[str, str]] = None,
        transport: Optional[httpx.BaseTransport] = None,
    ) -> None:
        super().__init__(base_url, api_key=api_key, headers=headers)
        self._http = httpx.Client(base_url=self.base_url, transport=transport)

    def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        request = self._request(method, body, deadline, request_id)
        with map_httpx_errors(request_id):
            response = self._http.request(
                request.method,
                request.path,
                json=request.body,
                headers=request.headers,
                timeout=request.timeout,
            )
        return self._answer(response, request_id)

    def ready(self, timeout: float) -> bool:
        """True when ``GET /readyz`` answers 200 (workers up, not draining)."""
        headers = self._headers_for(timeout, new_request_id())
        try:
            response = self._http.get(READY_PATH, headers=headers, timeout=timeout)
        except httpx.HTTPError:
            return False
        return response.status_code == 200

    def close(self) -> None:
        """Close the connections; safe to call twice."""
        self._http.close()


class AsyncHttpTransport(_HttpBase):
    """Asynchronous REST transport over one ``httpx.AsyncClient``."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: Optional[str] = None,
        headers: Optional[Mapping[str, str]] = None,
        transport: Optional[httpx.AsyncBaseTransport] = None,
    ) -> None:
        super().__init__(base_url, api_key=api_key, headers=headers)
        self._http = httpx.AsyncClient(base_url=self.base_url, transport=transport)

    async def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        request = self._request(method, body, deadline, request_id)
        with map_httpx_errors(request_id):
            response = await self._http.request(
                request.method,
                request.path,
                json=request.body,
                headers=request.headers,
                timeout=request.timeout,
            )
        return self._answer(response, request_id)

    async def ready(self, timeout: float) -> bool:
        """True when ``GET /readyz`` answers 200 (workers up, not draining)."""
        headers = self._headers_for(timeout, new_request_id())
        try:
            response = await self._http.get(READY_PATH, headers=headers, timeout=timeout)
        except httpx.HTTPError:
            return False
        return response.status_code == 200

    async def aclose(self) -> None:
        """Close the connections; safe to call twice."""
        await self._http.aclose()
