"""REST error responses: every error in SPEC §6's body ``{"error": {code, message, field?}}``.

Each :class:`CobraError` goes through one handler (looked up along the MRO) and
:func:`error_response`; FastAPI's own validation and HTTP errors are turned into the
same shape here. Every refusal that leaves through these handlers is counted in
``cobra_rejected_total`` here, whether the service or FastAPI's validation made it.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from cobra_ppm.errors import CobraError, InvalidInput, Overloaded, PayloadTooLarge
from cobra_ppm.server.admission import retry_after_header
from cobra_ppm.server.metrics import Metrics
from cobra_ppm.server.status import http_status
from cobra_ppm.server.telemetry import count_rejection

HTTP_CODES = {404: "not_found", 405: "method_not_allowed", 413: PayloadTooLarge.code}


def error_response(error: CobraError) -> JSONResponse:
    headers = {}
    if isinstance(error, Overloaded):
        headers["Retry-After"] = retry_after_header(error.retry_after)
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


def validation_error(exc: RequestValidationError) -> InvalidInput:
    """The first of pydantic's errors as the domain's InvalidInput, naming the field."""
    first = exc.errors()[0] if exc.errors() else {"loc": ("body",), "msg": "invalid"}
    loc = tuple(first.get("loc", ("body",)))
    field = field_path(loc)
    message = str(first.get("msg", "invalid"))
    if first.get("type") == "extra_forbidden":
        message = "unknown field"
    elif first.get("type") == "json_invalid":
        where = f" at character {loc[1]}" if len(loc) > 1 else ""
        field, message = "body", f"is not valid JSON{where}"
    return InvalidInput(field, message)


def install_error_handlers(app: FastAPI, metrics: Metrics) -> None:
    @app.exception_handler(CobraError)
    async def on_domain_error(request: Request, exc: CobraError) -> JSONResponse:
        count_rejection(metrics, "rest", exc)
        return error_response(exc)

    @app.exception_handler(StarletteHTTPException)
    async def on_http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:
            # FastAPI's "error parsing the body" (e.g. JSON nested past the parser's depth)
            error = InvalidInput("body", f"could not be parsed: {exc.detail}")
            count_rejection(metrics, "rest", error)
            return error_response(error)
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
        error = validation_error(exc)
        count_rejection(metrics, "rest", error)
        return error_response(error)
