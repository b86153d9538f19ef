"""The gRPC transport (grpc.aio): package ``cobra_ppm.v1``, service ``CobraPPM``.

Thin: a proto request becomes the same dict the REST handler builds, goes through
:class:`InferenceService`, and the answer dict becomes the proto response, both
by :mod:`cobra_ppm_client.v1.convert` (the one conversion, shared with the client). Errors
map through :mod:`cobra_ppm.server.status`; the trailing metadata carries
``cobra-code`` and ``cobra-field`` so clients can name the offending field.

Requests are decoded by a deserializer that never raises: garbage bytes on the
wire are INVALID_ARGUMENT, not an INTERNAL from inside grpc. Unknown fields
(from a newer or a wrong client) are rejected, as on REST.
"""

from __future__ import annotations

import json
import math
import uuid
from collections.abc import Awaitable, Callable
from typing import Any

import grpc
from google.protobuf import unknown_fields
from google.protobuf.message import DecodeError, Message

from cobra_ppm.errors import CobraError, InvalidInput, Overloaded, Unauthenticated
from cobra_ppm.server.admission import retry_after_header
from cobra_ppm.server.auth import client_name, key_matches, matching_key
from cobra_ppm.server.metrics import Metrics
from cobra_ppm.server.service import CallContext, InferenceService
from cobra_ppm.server.status import grpc_status
from cobra_ppm.server.telemetry import count_rejection
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1.convert import RPCS, SERVICE_NAME, to_dict, to_message

OPEN_METHOD_PREFIXES = ("/grpc.health.v1.Health/",)


def trailing_metadata(error: CobraError) -> tuple[tuple[str, str], ...]:
    """``cobra-code``, ``cobra-field`` and, when overloaded, when to try again.

    ``grpc-retry-pushback-ms`` is the key gRPC's own retry policy reads (gRFC A6) in
    every language: a client with a retry policy for RESOURCE_EXHAUSTED waits that
    long before its next attempt. ``retry-after`` (whole seconds) is the same hint
    as REST's header, for clients that read it themselves.
    """
    trailing = [("cobra-code", error.code)]
    if error.field is not None:
        trailing.append(("cobra-field", error.field))
    if isinstance(error, Overloaded):
        trailing.append(("retry-after", retry_after_header(error.retry_after)))
        trailing.append(("grpc-retry-pushback-ms", str(max(1, math.ceil(error.retry_after * 1e3)))))
    return tuple(trailing)


class ApiKeyInterceptor(grpc.aio.ServerInterceptor):
    """UNAUTHENTICATED for every method but health when API keys are on.

    An interceptor, not a check in the servicer, so reflection is covered too.
    """

    def __init__(self, keys: list[str], metrics: Metrics) -> None:
        self._keys = [k.encode() for k in keys]
        error = Unauthenticated("missing or wrong API key (metadata authorization: Bearer KEY)")

        async def deny(request_iterator: Any, context: grpc.aio.ServicerContext) -> None:
            count_rejection(metrics, "grpc", error)
            context.set_trailing_metadata(trailing_metadata(error))
            await context.abort(grpc.StatusCode.UNAUTHENTICATED, error.message)

        # stream-stream: the server then reads nothing, whatever the method's shape
        self._deny = grpc.stream_stream_rpc_method_handler(deny)

    async def intercept_service(
        self,
        continuation: Callable[[grpc.HandlerCallDetails], Awaitable[grpc.RpcMethodHandler]],
        handler_call_details: grpc.HandlerCallDetails,
    ) -> grpc.RpcMethodHandler:
        method = handler_call_details.method or ""
        if not self._keys or method.startswith(OPEN_METHOD_PREFIXES):
            return await continuation(handler_call_details)
        metadata = dict(handler_call_details.invocation_metadata or ())
        if key_matches(metadata.get("authorization"), self._keys):
            return await continuation(handler_call_details)
        return self._deny


class _Undecodable:
    def __init__(self, why: str) -> None:
        self.why = why


def _safe_decoder(message_type: type[Message]) -> Callable[[bytes], Any]:
    def decode(data: bytes) -> Any:
        try:
            return message_type.FromString(data)
        except (DecodeError, RuntimeError, ValueError) as exc:
            return _Undecodable(str(exc) or "malformed protobuf")

    return decode


def _check_unknown(message: Message, path: str = "") -> None:
    if len(unknown_fields.UnknownFieldSet(message)):
        numbers = sorted({f.field_number for f in unknown_fields.UnknownFieldSet(message)})
        raise InvalidInput(path or "body", f"unknown field number {numbers[0]}")
    for descriptor, value in message.ListFields():
        if descriptor.message_type is None:
            continue
        name = f"{path}.{descriptor.name}" if path else descriptor.name
        if descriptor.is_repeated:
            for i, item in enumerate(value):
                _check_unknown(item, f"{name}[{i}]")
        else:
            _check_unknown(value, name)


# -- the handlers -------------------------------------------------------------------


class CobraServicer:
    def __init__(self, service: InferenceService) -> None:
        self.service = service
        self._keys = [k.encode() for k in service.settings.api_keys]

    async def _call(
        self,
        request: Any,
        context: grpc.aio.ServicerContext,
        run: Callable[[dict[str, Any], CallContext], Awaitable[dict[str, Any]]] | None,
    ) -> dict[str, Any]:
        metadata = {k: v for k, v in (context.invocation_metadata() or ())}
        request_id = str(metadata.get("x-request-id") or uuid.uuid4().hex)
        # x-request-id goes back with the answer's headers, or with an error's trailers:
        # headers sent before a refusal would commit the call, and gRPC's retry policy
        # does not retry a committed call (gRFC A6), pushback or not
        try:
            if isinstance(request, _Undecodable):
                raise InvalidInput("body", f"could not decode the protobuf message: {request.why}")
            _check_unknown(request)
            body = to_dict(request, request=True)
            if run is None:
                answer = body
            else:
                auth = metadata.get("authorization")
                key = matching_key(auth, self._keys) if self._keys else None
                client = client_name(key, context.peer())
                ctx = CallContext("grpc", request_id, context.time_remaining(), client)
                answer = await run(body, ctx)
        except CobraError as exc:
            count_rejection(self.service.metrics, "grpc", exc)
            context.set_trailing_metadata((*trailing_metadata(exc), ("x-request-id", request_id)))
            await context.abort(grpc_status(exc), exc.message)
            raise AssertionError("unreachable") from exc  # abort raises
        await context.send_initial_metadata((("x-request-id", request_id),))
        return answer

    async def PredictStability(self, request: Any, context: grpc.aio.ServicerContext) -> Any:
        answer = await self._call(request, context, self.service.stability)
        return to_message(answer, pb.StabilityResponse)

    async def SelectNextBestAction(self, request: Any, context: grpc.aio.ServicerContext) -> Any:
        answer = await self._call(request, context, self.service.next_best_action)
        return to_message(answer, pb.NextBestActionResponse)

    async def Counterfactual(self, request: Any, context: grpc.aio.ServicerContext) -> Any:
        answer = await self._call(request, context, self.service.counterfactual)
        return to_message(answer, pb.CounterfactualResponse)

    async def GetInfo(self, request: Any, context: grpc.aio.ServicerContext) -> Any:
        await self._call(request, context, None)
        return pb.InfoResponse(json=json.dumps(self.service.info()))

    def handler(self) -> grpc.GenericRpcHandler:
        def rpc(fn: Any, request_type: type[Message]) -> grpc.RpcMethodHandler:
            return grpc.unary_unary_rpc_method_handler(
                fn,
                request_deserializer=_safe_decoder(request_type),
                response_serializer=lambda m: m.SerializeToString(),
            )

        return grpc.method_handlers_generic_handler(
            SERVICE_NAME,
            {r.name: rpc(getattr(self, r.name), r.request) for r in RPCS.values()},
        )
