"""gRPC clients: :class:`GrpcClient` (blocking) and :class:`AsyncGrpcClient` (``grpc.aio``).

They are :class:`~cobra_ppm_client.Client` / :class:`~cobra_ppm_client.AsyncClient`
over a :class:`~cobra_ppm_client.transports.grpc.GrpcTransport`: the same arguments
and the same typed results as the REST clients. Install the extra:
``pip install 'cobra-ppm-client[grpc]'``.

Example (with a server on the default gRPC port; start one with ``cobra-ppm serve``)::

    from cobra_ppm_client import GrpcClient

    with GrpcClient("127.0.0.1:50051", timeout=60.0) as client:
        result = client.stability(
            {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0.01, 0, 0.1125]}]},
            samples=50,
            seed=1,
        )
        print(result.p_stable, result.ess)

The call's deadline is the gRPC deadline; ``api_key`` is sent as the metadata
``authorization: Bearer KEY``; a ``x-request-id`` is sent with every call. Status
codes map to :mod:`cobra_ppm_client.errors` (``cobra-code`` / ``cobra-field``
trailing metadata, when the server sends them, refine the class and name the field).
"""

from __future__ import annotations

from typing import Optional

import grpc

from cobra_ppm_client.client import AsyncClient, Client
from cobra_ppm_client.retry import RetryPolicy
from cobra_ppm_client.transports.grpc import AsyncGrpcTransport, ChannelOptions, GrpcTransport


class GrpcClient(Client):
    """Blocking gRPC client over one channel. Thread-safe; reuse one instance.

    ``credentials`` (``grpc.ssl_channel_credentials()``) makes a TLS channel;
    ``options`` are gRPC channel options.
    """

    transport: GrpcTransport

    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        api_key: Optional[str] = None,
        timeout: Optional[float] = 30.0,
        retry: Optional[RetryPolicy] = None,
        credentials: Optional[grpc.ChannelCredentials] = None,
        options: Optional[ChannelOptions] = None,
    ) -> None:
        super().__init__(
            GrpcTransport(target, api_key=api_key, credentials=credentials, options=options),
            timeout=timeout,
            retry=retry,
        )
        self.target = target
        self.api_key = api_key

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.target!r}, timeout={self.timeout!r})"

    def __enter__(self) -> GrpcClient:
        return self


class AsyncGrpcClient(AsyncClient):
    """Asynchronous gRPC client (``grpc.aio``); the same methods, awaited.

    The channel is opened on first use, inside the running event loop.

    Example::

        import asyncio
        from cobra_ppm_client import AsyncGrpcClient

        async def main() -> None:
            async with AsyncGrpcClient("127.0.0.1:50051") as client:
                choice = await client.next_best_action(
                    {"blocks": [{"position": [0, 0, 0.0375]}, {"position": [0.02, 0, 0.1125]}]},
                    grid=(3, 3),
                    seed=4,
                )
                print(choice.action, choice.feasible)

        asyncio.run(main())
    """

    transport: AsyncGrpcTransport

    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        api_key: Optional[str] = None,
        timeout: Optional[float] = 30.0,
        retry: Optional[RetryPolicy] = None,
        credentials: Optional[grpc.ChannelCredentials] = None,
        options: Optional[ChannelOptions] = None,
    ) -> None:
        super().__init__(
            AsyncGrpcTransport(target, api_key=api_key, credentials=credentials, options=options),
            timeout=timeout,
            retry=retry,
        )
        self.target = target
        self.api_key = api_key

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.target!r}, timeout={self.timeout!r})"

    async def __aenter__(self) -> AsyncGrpcClient:
        return self
