"""The REST transport (FastAPI): thin handlers over :class:`InferenceService`.

Maps JSON to dicts and back, request ids, ``x-timeout-ms`` deadlines, API keys,
the body-size limit, and errors: every :class:`CobraError` through one handler
(looked up along the MRO) into SPEC §6's body ``{"error": {code, message, field?}}``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import uuid
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from cobra_ppm import __version__
from cobra_ppm.errors import (
    CobraError,
    DeadlineExceeded,
    InvalidInput,
    NotReady,
    Overloaded,
    PayloadTooLarge,
    Unauthenticated,
)
from cobra_ppm.server.auth import key_matches
from cobra_ppm.server.metrics import CONTENT_TYPE
from cobra_ppm.server.schemas import (
    ErrorBody,
    NextBestActionRequest,
    NextBestActionResponse,
    StabilityRequest,
    StabilityResponse,
    document_limits,
)
from cobra_ppm.server.service import CallContext, InferenceService
from cobra_ppm.server.status import http_status

OPEN_PATHS = frozenset({"/healthz", "/readyz"})
ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorBody} for code in (401, 413, 422, 429, 503, 504)
}


def error_response(error: CobraError) -> JSONResponse:
    headers = {}
    if isinstance(error, Overloaded):
        headers["Retry-After"] = str(max(1, math.ceil(error.retry_after)))
    return JSONResponse(error.to_body(), status_code=http_status(error), headers=headers)


def field_path(loc: tuple[Any, ...]) -> str:
    """('body', 'tower', 'blocks', 0, 'size') -> 'tower.blocks[0].size'."""
    parts: list[str] = []
    for item in loc[1:] if loc and loc[0] == "body" else loc:
        if isinstance(item, int):
            parts[-1:] = [f"{parts[-1]}[{item}]"] if parts else [f"[{item}]"]
        elif isinstance(item, str) and (
            "[" in item or item in {"float", "int", "str", "bool", "constrained-list"}
        ):
            continue  # a union member's tag, not a field
        else:
            parts.append(str(item))
    return ".".join(parts) or "body"


HTTP_CODES = {404: "not_found", 405: "method_not_allowed", 413: PayloadTooLarge.code}


class BodyLimit:
    """Pure ASGI middleware: 413 for bodies past ``limit`` bytes, declared or streamed.

    A declared ``content-length`` past the limit is refused before any byte is read;
    a chunked body is read here, up to the limit, and refused the moment it passes
    it. The (bounded) body is then replayed to the app, so no handler can read more.
    """

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        too_large = error_response(PayloadTooLarge(f"request body exceeds {self.limit} bytes"))
        too_large.headers["connection"] = "close"
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > self.limit:
                await too_large(scope, receive, send)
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
                await too_large(scope, receive, send)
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


async def _disconnected(request: Request) -> None:
    """Return when the client closes the connection (the body has been read already)."""
    while (await request.receive())["type"] != "http.disconnect":
        pass


async def unless_abandoned(request: Request, work: Awaitable[dict[str, Any]]) -> dict[str, Any]:
    """Await ``work``, cancelling it if the client goes away first.

    Without this a client that gives up (its own timeout, no ``x-timeout-ms``) leaves
    its query computing, and the next request on that worker waits for it.
    """
    task = asyncio.ensure_future(work)
    watcher = asyncio.ensure_future(_disconnected(request))
    try:
        await asyncio.wait({task, watcher}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        watcher.cancel()
    if not task.done():
        task.cancel()  # the pool sets the worker's cancel event
        with contextlib.suppress(asyncio.CancelledError, CobraError):
            await task
        # nobody reads this answer; the request's log line says "cancelled"
        raise DeadlineExceeded("the client closed the connection; the computation was cancelled")
    return task.result()


def create_app(service: InferenceService) -> FastAPI:
    settings = service.settings
    app = FastAPI(
        title="COBRA-PPM",
        version=__version__,
        description="Causal Bayesian reasoning for robot block stacking: tower stability "
        "and next-best placement from a Pyro model with PyBullet transitions. SI units.",
    )
    keys = [k.encode() for k in settings.api_keys]

    @app.middleware("http")
    async def request_context(
        request: Request, call_next: Callable[[Request], Awaitable[Response]]
    ) -> Response:
        request_id = request.headers.get("x-request-id") or uuid.uuid4().hex
        request.state.request_id = request_id
        if (
            keys
            and request.url.path not in OPEN_PATHS
            and not key_matches(request.headers.get("authorization"), keys)
        ):
            response: Response = error_response(
                Unauthenticated("missing or wrong API key (Authorization: Bearer KEY)")
            )
            response.headers["x-request-id"] = request_id
            return response
        response = await call_next(request)
        response.headers["x-request-id"] = request_id
        return response

    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)

    @app.exception_handler(CobraError)
    async def on_domain_error(request: Request, exc: CobraError) -> JSONResponse:
        return error_response(exc)

    @app.exception_handler(StarletteHTTPException)
    async def on_http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:
            # FastAPI's "error parsing the body" (e.g. JSON nested past the parser's depth)
            return error_response(InvalidInput("body", f"could not be parsed: {exc.detail}"))
        code = HTTP_CODES.get(exc.status_code, "http_error")
        return JSONResponse(
            {"error": {"code": code, "message": str(exc.detail)}},
            status_code=exc.status_code,
            headers=exc.headers,
        )

    @app.exception_handler(Exception)
    async def on_bug(request: Request, exc: Exception) -> JSONResponse:
        # a 500 is always a bug: answer in the contract's shape, the traceback goes to the log
        return JSONResponse(
            {"error": {"code": "internal", "message": "internal error; see the server log"}},
            status_code=500,
        )

    @app.exception_handler(RequestValidationError)
    async def on_validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {"loc": ("body",), "msg": "invalid"}
        loc = tuple(first.get("loc", ("body",)))
        field = field_path(loc)
        message = str(first.get("msg", "invalid"))
        if first.get("type") == "extra_forbidden":
            message = "unknown field"
        elif first.get("type") == "json_invalid":
            where = f" at character {loc[1]}" if len(loc) > 1 else ""
            field, message = "body", f"is not valid JSON{where}"
        return error_response(InvalidInput(field, message))

    def context(request: Request, transport: str = "rest") -> CallContext:
        timeout = None
        raw = request.headers.get("x-timeout-ms")
        if raw is not None:
            try:
                timeout = float(raw) / 1e3
            except ValueError:
                raise InvalidInput("x-timeout-ms", "must be a number of milliseconds") from None
            if not math.isfinite(timeout) or timeout <= 0:
                raise InvalidInput("x-timeout-ms", "must be a positive number of milliseconds")
        return CallContext(transport, request.state.request_id, timeout)

    @app.post(
        "/v1/stability",
        response_model=StabilityResponse,
        responses=ERRORS,
        response_model_exclude_none=True,
    )
    async def stability(body: StabilityRequest, request: Request) -> dict[str, Any]:
        """P(IsStable | z): is the perceived tower really standing?"""
        work = service.stability(body.model_dump(exclude_none=True), context(request))
        return await unless_abandoned(request, work)

    @app.post(
        "/v1/next-best-action",
        response_model=NextBestActionResponse,
        response_model_exclude_none=True,
        responses=ERRORS,
    )
    async def next_best_action(body: NextBestActionRequest, request: Request) -> dict[str, Any]:
        """Φ_a under do(A = a) for each grid candidate, and the chosen placement."""
        work = service.next_best_action(body.model_dump(exclude_none=True), context(request))
        return await unless_abandoned(request, work)

    @app.get("/healthz")
    async def healthz() -> dict[str, str]:
        """Liveness: the process answers."""
        return {"status": "ok"}

    @app.get("/readyz", responses={503: {"model": ErrorBody}})
    async def readyz() -> Response:
        """Readiness: every worker up and answering, not draining."""
        if not service.ready:
            why = (
                "draining"
                if service.draining
                else (f"{service.pool.alive} of {service.pool.size} workers up")
            )
            return error_response(NotReady(f"not ready: {why}"))
        return JSONResponse({"status": "ready", "workers": service.pool.alive})

    @app.get("/metrics")
    async def metrics() -> Response:
        """Prometheus text exposition."""
        return Response(service.metrics.render(), media_type=CONTENT_TYPE)

    plain_openapi = app.openapi

    def openapi_with_limits() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = document_limits(
                plain_openapi(), service.defaults.limits, min_sigma=settings.min_sigma
            )
        return app.openapi_schema

    app.openapi = openapi_with_limits  # type: ignore[method-assign]

    @app.get("/v1/info")
    async def info() -> dict[str, Any]:
        """Versions, defaults, limits and pool size."""
        return service.info()

    return app
