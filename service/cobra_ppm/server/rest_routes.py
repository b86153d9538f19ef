"""The REST routes: the queries, the probes, ``/metrics`` and ``/v1/info``.

Each handler maps its validated body to the service's dict and awaits the answer,
cancelling the computation if the client goes away first.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Awaitable
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response

from cobra_ppm.errors import CobraError, DeadlineExceeded, NotReady
from cobra_ppm.server.metrics import CONTENT_TYPE
from cobra_ppm.server.rest_deps import Context, ServiceDep
from cobra_ppm.server.rest_errors import error_response
from cobra_ppm.server.schemas import (
    CounterfactualRequest,
    CounterfactualResponse,
    ErrorBody,
    NextBestActionRequest,
    NextBestActionResponse,
    StabilityRequest,
    StabilityResponse,
)

ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorBody} for code in (401, 413, 422, 429, 503, 504)
}
OVERLOADED_HEADERS = {
    "Retry-After": {
        "description": "Seconds to wait before trying again (429 only).",
        "schema": {"type": "integer", "minimum": 1},
    }
}
QUERY_ERRORS: dict[int | str, dict[str, Any]] = {
    **ERRORS,
    429: {"model": ErrorBody, "headers": OVERLOADED_HEADERS},
}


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


queries = APIRouter(prefix="/v1")


@queries.post(
    "/stability",
    response_model=StabilityResponse,
    responses=QUERY_ERRORS,
    response_model_exclude_none=True,
)
async def stability(
    body: StabilityRequest, request: Request, service: ServiceDep, ctx: Context
) -> dict[str, Any]:
    """P(IsStable | z): is the perceived tower really standing?"""
    work = service.stability(body.model_dump(exclude_none=True), ctx)
    return await unless_abandoned(request, work)


@queries.post(
    "/next-best-action",
    response_model=NextBestActionResponse,
    response_model_exclude_none=True,  # confidence: adaptive answers only
    responses=QUERY_ERRORS,
)
async def next_best_action(
    body: NextBestActionRequest, request: Request, service: ServiceDep, ctx: Context
) -> dict[str, Any]:
    """Φ_a under do(A = a) for each grid candidate, and the chosen placement."""
    work = service.next_best_action(body.model_dump(exclude_none=True), ctx)
    return await unless_abandoned(request, work)


@queries.post(
    "/counterfactual",
    response_model=CounterfactualResponse,
    response_model_exclude_none=True,
    responses=QUERY_ERRORS,
)
async def counterfactual(
    body: CounterfactualRequest, request: Request, service: ServiceDep, ctx: Context
) -> dict[str, Any]:
    """It fell (or stood) at the commanded action: P(IsStable at a' | that evidence)."""
    work = service.counterfactual(body.model_dump(exclude_none=True), ctx)
    return await unless_abandoned(request, work)


@queries.get("/info", responses={401: {"model": ErrorBody}})
async def info(service: ServiceDep) -> dict[str, Any]:
    """Versions, defaults, limits and pool size."""
    return service.info()


operations = APIRouter()


@operations.get("/healthz")
async def healthz() -> dict[str, str]:
    """Liveness: the process answers."""
    return {"status": "ok"}


@operations.get("/readyz", responses={503: {"model": ErrorBody}})
async def readyz(service: ServiceDep) -> Response:
    """Readiness: every worker up and answering, not draining (gRPC health says the same)."""
    ready, why = service.readiness()
    if not ready:
        return error_response(NotReady(f"not ready: {why}"))
    return JSONResponse({"status": "ready", "workers": service.pool.alive})


@operations.get(
    "/metrics",
    response_class=Response,
    responses={
        200: {
            "description": "Prometheus text exposition format 0.0.4.",
            "content": {CONTENT_TYPE.split(";")[0]: {"schema": {"type": "string"}}},
        },
        401: {"model": ErrorBody},
    },
)
async def metrics(service: ServiceDep) -> Response:
    """Prometheus metrics of this server process."""
    return Response(service.metrics.render(), media_type=CONTENT_TYPE)
