"""REST clients: :class:`HttpClient` (blocking) and :class:`AsyncHttpClient`.

They are :class:`~cobra_ppm_client.Client` / :class:`~cobra_ppm_client.AsyncClient`
over an :class:`~cobra_ppm_client.transports.http.HttpTransport`; only httpx is needed.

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

from typing import Mapping, Optional

import httpx

from cobra_ppm_client.client import AsyncClient, Client
from cobra_ppm_client.retry import RetryPolicy
from cobra_ppm_client.transports.http import AsyncHttpTransport, HttpTransport


class HttpClient(Client):
    """Blocking REST client. Thread-safe; reuse one instance (it keeps connections open).

    ``transport`` is an httpx transport to use instead of the network (tests pass
    ``httpx.MockTransport``).
    """

    transport: HttpTransport

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: Optional[str] = None,
        timeout: Optional[float] = 30.0,
        retry: Optional[RetryPolicy] = None,
        headers: Optional[Mapping[str, str]] = None,
        transport: Optional[httpx.BaseTransport] = None,
    ) -> None:
        super().__init__(
            HttpTransport(base_url, api_key=api_key, headers=headers, transport=transport),
            timeout=timeout,
            retry=retry,
        )
        self.base_url = self.transport.base_url
        self.api_key = api_key

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.base_url!r}, timeout={self.timeout!r})"

    def __enter__(self) -> HttpClient:
        return self


class AsyncHttpClient(AsyncClient):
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

    transport: AsyncHttpTransport

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: Optional[str] = None,
        timeout: Optional[float] = 30.0,
        retry: Optional[RetryPolicy] = None,
        headers: Optional[Mapping[str, str]] = None,
        transport: Optional[httpx.AsyncBaseTransport] = None,
    ) -> None:
        super().__init__(
            AsyncHttpTransport(base_url, api_key=api_key, headers=headers, transport=transport),
            timeout=timeout,
            retry=retry,
        )
        self.base_url = self.transport.base_url
        self.api_key = api_key

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.base_url!r}, timeout={self.timeout!r})"

    async def __aenter__(self) -> AsyncHttpClient:
        return self
