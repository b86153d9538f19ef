"""gRPC clients: :class:`GrpcClient` (blocking) and :class:`AsyncGrpcClient` (``grpc.aio``).

They take the same arguments and give the same typed results as the REST
clients; the request is built as the REST body and converted to the
``cobra_ppm.v1`` messages, so a field the proto does not have fails here the way
the server would fail it on REST.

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

import json
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import grpc
import grpc.aio

from cobra_ppm.v1 import cobra_ppm_pb2 as pb
from cobra_ppm.v1 import cobra_ppm_pb2_grpc as pb_grpc
from cobra_ppm_client import _proto
from cobra_ppm_client._call import async_call_with_retries, auth_value, call_with_retries
from cobra_ppm_client.errors import ApiError, error_from_grpc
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

ChannelOptions = Sequence[tuple[str, Any]]


def _metadata_dict(pairs: Iterable[Any] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for key, value in pairs or ():
        out[str(key).lower()] = value.decode() if isinstance(value, bytes) else str(value)
    return out


def _mapped(error: grpc.RpcError, request_id: str) -> ApiError:
    """A gRPC error (sync or aio) as the client's exception."""
    code = error.code()
    name = code.name if code is not None else "UNKNOWN"
    return error_from_grpc(
        name,
        error.details(),
        _metadata_dict(error.trailing_metadata()),
        request_id=request_id,
    )


class _GrpcBase:
    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        api_key: str | None = None,
        timeout: float | None = 30.0,
        retry: RetryPolicy | None = None,
        credentials: grpc.ChannelCredentials | None = None,
        options: ChannelOptions | None = None,
    ) -> None:
        self.target = target
        self.api_key = api_key
        self.timeout = timeout
        self.retry = retry if retry is not None else RetryPolicy()
        self._credentials = credentials
        self._options = list(options or ())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.target!r}, timeout={self.timeout!r})"

    def _metadata(self, request_id: str) -> tuple[tuple[str, str], ...]:
        metadata = [("x-request-id", request_id)]
        if self.api_key is not None:
            metadata.append(("authorization", auth_value(self.api_key)))
        return tuple(metadata)

    def _deadline(self, timeout: float | None) -> float | None:
        return timeout if timeout is not None else self.timeout

    @staticmethod
    def _messages(
        request: StabilityRequest | NextBestActionRequest,
    ) -> tuple[str, Any, Callable[[Any], Any]]:
        """(stub method name, proto request, proto response -> typed result)."""
        if isinstance(request, StabilityRequest):
            return (
                "PredictStability",
                _proto.stability_request(request.to_dict()),
                _proto.stability_result,
            )
        return (
            "SelectNextBestAction",
            _proto.next_best_action_request(request.to_dict()),
            _proto.next_best_action_result,
        )


class GrpcClient(_GrpcBase):
    """Blocking gRPC client over one channel. Thread-safe; reuse one instance.

    ``credentials`` (``grpc.ssl_channel_credentials()``) makes a TLS channel;
    ``options`` are gRPC channel options.
    """

    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        api_key: str | None = None,
        timeout: float | None = 30.0,
        retry: RetryPolicy | None = None,
        credentials: grpc.ChannelCredentials | None = None,
        options: ChannelOptions | None = None,
    ) -> None:
        super().__init__(
            target,
            api_key=api_key,
            timeout=timeout,
            retry=retry,
            credentials=credentials,
            options=options,
        )
        if credentials is None:
            self._channel = grpc.insecure_channel(target, options=self._options)
        else:
            self._channel = grpc.secure_channel(target, credentials, options=self._options)
        self._stub = pb_grpc.CobraPPMStub(self._channel)

    def __enter__(self) -> GrpcClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the channel; safe to call twice."""
        self._channel.close()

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
        """P(tower really stands | perceived tower): ``PredictStability``."""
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
        """Where to place the next block: ``SelectNextBestAction``."""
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
        """Send a prepared request."""
        method, message, result = self._messages(request)
        rpc = getattr(self._stub, method)

        def attempt(remaining: float | None, rid: str) -> Any:
            try:
                response = rpc(message, timeout=remaining, metadata=self._metadata(rid))
            except grpc.RpcError as error:
                raise _mapped(error, rid) from error
            return result(response)

        return call_with_retries(
            attempt, timeout=self._deadline(timeout), retry=self.retry, request_id=request_id
        )

    def info(self, *, timeout: float | None = None) -> dict[str, Any]:
        """``GetInfo``: the same document as ``GET /v1/info``."""

        def attempt(remaining: float | None, rid: str) -> Any:
            try:
                return self._stub.GetInfo(
                    pb.InfoRequest(), timeout=remaining, metadata=self._metadata(rid)
                )
            except grpc.RpcError as error:
                raise _mapped(error, rid) from error

        response = call_with_retries(attempt, timeout=self._deadline(timeout), retry=self.retry)
        return dict(json.loads(response.json))


class AsyncGrpcClient(_GrpcBase):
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

    _channel: grpc.aio.Channel | None = None

    async def __aenter__(self) -> AsyncGrpcClient:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the channel; safe to call twice."""
        if self._channel is not None:
            channel, self._channel = self._channel, None
            await channel.close()

    def _stub(self) -> pb_grpc.CobraPPMStub:
        if self._channel is None:
            if self._credentials is None:
                self._channel = grpc.aio.insecure_channel(self.target, options=self._options)
            else:
                self._channel = grpc.aio.secure_channel(
                    self.target, self._credentials, options=self._options
                )
        return pb_grpc.CobraPPMStub(self._channel)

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
        """P(tower really stands | perceived tower): ``PredictStability``."""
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
        """Where to place the next block: ``SelectNextBestAction``."""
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
        """Send a prepared request."""
        method, message, result = self._messages(request)
        rpc = getattr(self._stub(), method)

        async def attempt(remaining: float | None, rid: str) -> Any:
            try:
                response = await rpc(message, timeout=remaining, metadata=self._metadata(rid))
            except grpc.RpcError as error:
                raise _mapped(error, rid) from error
            return result(response)

        return await async_call_with_retries(
            attempt, timeout=self._deadline(timeout), retry=self.retry, request_id=request_id
        )

    async def info(self, *, timeout: float | None = None) -> dict[str, Any]:
        """``GetInfo``: the same document as ``GET /v1/info``."""
        stub = self._stub()

        async def attempt(remaining: float | None, rid: str) -> Any:
            try:
                return await stub.GetInfo(
                    pb.InfoRequest(), timeout=remaining, metadata=self._metadata(rid)
                )
            except grpc.RpcError as error:
                raise _mapped(error, rid) from error

        response = await async_call_with_retries(
            attempt, timeout=self._deadline(timeout), retry=self.retry
        )
        return dict(json.loads(response.json))
