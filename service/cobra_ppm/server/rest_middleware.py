"""REST middleware: request ids and API keys, and the body-size limit.

Both refuse before any route runs, so each counts its refusals (401, 413) itself.
"""

from __future__ import annotations

import uuid
from collections.abc import Awaitable, Callable

from fastapi import FastAPI, Request
from fastapi.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from cobra_ppm.errors import PayloadTooLarge, Unauthenticated
from cobra_ppm.server.auth import client_name, matching_key
from cobra_ppm.server.metrics import Metrics
from cobra_ppm.server.rest_errors import error_response
from cobra_ppm.server.telemetry import count_rejection

# open without a key: the probes (kubelet and Docker send no credentials)
OPEN_PATHS = frozenset({"/healthz", "/readyz"})


def install_request_context(
    app: FastAPI, api_keys: list[str], metrics: Metrics, draining: Callable[[], bool]
) -> None:
    """``x-request-id`` in and out (a new one when absent); 401 without a right key.

    While the server drains, every response says ``Connection: close``: a client then
    sends its next request on a new connection (refused with 503 while the listener is
    open, or at connect once it is closed), never on a keep-alive connection the server
    is about to close, where it would be lost in transit (a RemoteProtocolError, not a
    refusal the client can tell from a lost answer)."""
    keys = [k.encode() for k in api_keys]

    def finish(response: Response, request_id: str) -> Response:
        response.headers["x-request-id"] = request_id
        if draining():
            response.headers["connection"] = "close"
        return response

    @app.middleware("http")
    async def request_context(
        request: Request, call_next: Callable[[Request], Awaitable[Response]]
    ) -> Response:
        request_id = request.headers.get("x-request-id") or uuid.uuid4().hex
        request.state.request_id = request_id
        key = matching_key(request.headers.get("authorization"), keys) if keys else None
        peer = f"{request.client.host}:{request.client.port}" if request.client else None
        request.state.client = client_name(key, peer)
        if keys and request.url.path not in OPEN_PATHS and key is None:
            error = Unauthenticated("missing or wrong API key (Authorization: Bearer KEY)")
            count_rejection(metrics, "rest", error)
            return finish(error_response(error), request_id)
        return finish(await call_next(request), request_id)


class BodyLimit:
    """Pure ASGI middleware: 413 for bodies past ``limit`` bytes, declared or streamed.

    A declared ``content-length`` past the limit is refused before any byte is read;
    a chunked body is read here, up to the limit, and refused the moment it passes
    it. The (bounded) body is then replayed to the app, so no handler can read more.
    """

    def __init__(self, app: ASGIApp, limit: int, metrics: Metrics) -> None:
        self.app, self.limit, self.metrics = app, limit, metrics

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        error = PayloadTooLarge(f"request body exceeds {self.limit} bytes")
        count_rejection(self.metrics, "rest", error)
        too_large = error_response(error)
        too_large.headers["connection"] = "close"
        await too_large(scope, receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > self.limit:
                await self._refuse(scope, receive, send)
                return
        chunks: list[bytes] = []
        seen = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            seen += len(chunk)
            if seen > self.limit:
                await self._refuse(scope, receive, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
