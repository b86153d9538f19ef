"""Shared FastAPI dependencies: the service and the per-call context.

Routes declare ``service: ServiceDep`` and ``ctx: Context`` instead of reading the
request themselves (the FastAPI template's ``Annotated[..., Depends(...)]`` aliases).
"""

from __future__ import annotations

import math
from typing import Annotated

from fastapi import Depends, Request

from cobra_ppm.errors import InvalidInput
from cobra_ppm.server.service import CallContext, InferenceService


def get_service(request: Request) -> InferenceService:
    service: InferenceService = request.app.state.service
    return service


def call_context(request: Request) -> CallContext:
    """Request id (set by the middleware) and the ``x-timeout-ms`` deadline, if sent."""
    timeout = None
    raw = request.headers.get("x-timeout-ms")
    if raw is not None:
        try:
            timeout = float(raw) / 1e3
        except ValueError:
            raise InvalidInput("x-timeout-ms", "must be a number of milliseconds") from None
        if not math.isfinite(timeout) or timeout <= 0:
            raise InvalidInput("x-timeout-ms", "must be a positive number of milliseconds")
    client = getattr(request.state, "client", None)
    return CallContext("rest", request.state.request_id, timeout, client)


ServiceDep = Annotated[InferenceService, Depends(get_service)]
Context = Annotated[CallContext, Depends(call_context)]
