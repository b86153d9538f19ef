"""gRPC over grpcio: :class:`GrpcTransport` (blocking) and :class:`AsyncGrpcTransport` (aio).

Needs the ``[grpc]`` extra. One attempt is one unary RPC of ``cobra_ppm.v1.CobraPPM``:
the body is converted to the request message by :mod:`cobra_ppm_client.v1.convert`
(a field the proto does not have fails here, before sending, the way the server
would fail it on REST), the deadline is the gRPC deadline, the API key and the
request id travel as metadata. A status maps to :mod:`cobra_ppm_client.errors` in
:func:`map_grpc_errors` (``cobra-code`` / ``cobra-field`` trailing metadata, when
the server sends them, refine the class and name the field).
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from typing import Any, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple

import grpc
import grpc.aio
from google.protobuf.message import Message

from cobra_ppm_client._call import auth_value
from cobra_ppm_client.errors import ServerError, error_from_grpc
from cobra_ppm_client.transports.base import INFO
from cobra_ppm_client.v1 import convert

ChannelOptions = Sequence[Tuple[str, Any]]
HEALTH_CHECK = "/grpc.health.v1.Health/Check"
# grpc.health.v1.HealthCheckResponse{status: SERVING}: field 1, varint 1. The health
# messages are not part of this package's proto, and this one answer is all we read.
_SERVING = b"\x08\x01"


def _metadata_dict(pairs: Optional[Iterable[Any]]) -> Dict[str, str]:
    out: Dict[str, str] = {}
    for key, value in pairs or ():
        out[str(key).lower()] = value.decode() if isinstance(value, bytes) else str(value)
    return out


@contextmanager
def map_grpc_errors(request_id: str) -> Iterator[None]:
    """grpcio's errors (blocking or aio) as the client's: the one translation of this transport."""
    try:
        yield
    except grpc.RpcError as error:
        code = error.code()
        raise error_from_grpc(
            code.name if code is not None else "UNKNOWN",
            error.details(),
            _metadata_dict(error.trailing_metadata()),
            request_id=request_id,
        ) from error


class _GrpcBase:
    """Configuration, and the parts of an attempt that do no I/O."""

    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        api_key: Optional[str] = None,
        credentials: Optional[grpc.ChannelCredentials] = None,
        options: Optional[ChannelOptions] = None,
    ) -> None:
        self.target = target
        self.api_key = api_key
        self._credentials = credentials
        self._options = list(options or ())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.target!r})"

    def _metadata(self, request_id: str) -> Tuple[Tuple[str, str], ...]:
        metadata = [("x-request-id", request_id)]
        if self.api_key is not None:
            metadata.append(("authorization", auth_value(self.api_key)))
        return tuple(metadata)

    @staticmethod
    def _rpc(method: str) -> convert.Rpc:
        if method not in convert.RPCS:
            raise ValueError(f"unknown method {method!r}; expected one of {sorted(convert.RPCS)}")
        return convert.RPCS[method]

    @staticmethod
    def _answer(method: str, message: Message, request_id: str) -> Dict[str, Any]:
        if method != INFO:
            return convert.to_dict(message)
        try:  # GetInfo carries the /v1/info document as JSON text
            document = json.loads(message.json)
        except ValueError as exc:
            raise ServerError(
                f"GetInfo answered with bad JSON: {exc}", request_id=request_id
            ) from exc
        if not isinstance(document, dict):
            raise ServerError(
                "GetInfo answered with JSON that is not an object", request_id=request_id
            )
        return document

    def _callables(self, channel: Any) -> Dict[str, Any]:
        calls = {
            method: channel.unary_unary(
                f"/{convert.SERVICE_NAME}/{rpc.name}",
                request_serializer=rpc.request.SerializeToString,
                response_deserializer=rpc.response.FromString,
            )
            for method, rpc in convert.RPCS.items()
        }
        calls[HEALTH_CHECK] = channel.unary_unary(HEALTH_CHECK)  # bytes in, bytes out
        return calls


class GrpcTransport(_GrpcBase):
    """Blocking gRPC transport over one channel (thread-safe).

    ``credentials`` (``grpc.ssl_channel_credentials()``) makes a TLS channel;
    ``options`` are gRPC channel options.
    """

    def __init__(
        self,
        target: str = "127.0.0.1:50051",
        *,
        api_key: Optional[str] = None,
        credentials: Optional[grpc.ChannelCredentials] = None,
        options: Optional[ChannelOptions] = None,
    ) -> None:
        super().__init__(target, api_key=api_key, credentials=credentials, options=options)
        if credentials is None:
            self._channel = grpc.insecure_channel(target, options=self._options)
        else:
            self._channel = grpc.secure_channel(target, credentials, options=self._options)
        self._calls = self._callables(self._channel)

    def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        rpc = self._rpc(method)
        message = convert.to_message(body, rpc.request)
        with map_grpc_errors(request_id):
            response = self._calls[method](
                message, timeout=deadline, metadata=self._metadata(request_id)
            )
        return self._answer(method, response, request_id)

    def ready(self, timeout: float) -> bool:
        """True when the standard gRPC health service says SERVING."""
        try:
            answer = self._calls[HEALTH_CHECK](b"", timeout=timeout)
        except grpc.RpcError:
            return False
        return bool(answer == _SERVING)

    def close(self) -> None:
        """Close the channel; safe to call twice."""
        self._channel.close()


class AsyncGrpcTransport(_GrpcBase):
    """Asynchronous gRPC transport (``grpc.aio``); the channel opens on first use,
    inside the running event loop."""

    _channel: Optional[grpc.aio.Channel] = None
    _calls: Dict[str, Any]

    def _open(self) -> Dict[str, Any]:
        if self._channel is None:
            if self._credentials is None:
                self._channel = grpc.aio.insecure_channel(self.target, options=self._options)
            else:
                self._channel = grpc.aio.secure_channel(
                    self.target, self._credentials, options=self._options
                )
            self._calls = self._callables(self._channel)
        return self._calls

    async def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        rpc = self._rpc(method)
        message = convert.to_message(body, rpc.request)
        calls = self._open()
        with map_grpc_errors(request_id):
            response = await calls[method](
                message, timeout=deadline, metadata=self._metadata(request_id)
            )
        return self._answer(method, response, request_id)

    async def ready(self, timeout: float) -> bool:
        """True when the standard gRPC health service says SERVING."""
        try:
            answer = await self._open()[HEALTH_CHECK](b"", timeout=timeout)
        except grpc.RpcError:
            return False
        return bool(answer == _SERVING)

    async def aclose(self) -> None:
        """Close the channel; safe to call twice."""
        if self._channel is not None:
            channel, self._channel = self._channel, None
            await channel.close()


__all__: List[str] = ["AsyncGrpcTransport", "GrpcTransport", "map_grpc_errors"]
