"""The client's exception hierarchy, mapped from the server's error body and gRPC status.

Every error a client method raises is a :class:`CobraClientError`; catch that one
class to handle them all, or a leaf to handle one case::

    CobraClientError
    ├── ApiError                 the server answered with an error (SPEC §6 error body)
    │   ├── InvalidArgument      422 / INVALID_ARGUMENT   .field names the offending field
    │   ├── Unauthenticated      401 / UNAUTHENTICATED
    │   ├── PayloadTooLarge      413 / RESOURCE_EXHAUSTED (code "payload_too_large")
    │   ├── Overloaded           429 / RESOURCE_EXHAUSTED .retry_after from Retry-After  [retried]
    │   ├── Unavailable          503 / UNAVAILABLE        not ready, draining              [retried]
    │   ├── DeadlineExceeded     504 / DEADLINE_EXCEEDED  (also the client's own deadline)
    │   └── ServerError          500 / INTERNAL and anything unexpected: a server bug
    └── TransportError           no answer: connection refused or reset, protocol error  [retried
                                 when the connection could not be made]

The REST body ``{"error": {"code", "message", "field"?}}`` and the gRPC status
(with the trailing metadata ``cobra-code`` and ``cobra-field`` when the server
sends them) map to the same classes with the same messages, so code that handles
errors does not care which transport it used.

This module imports only the standard library.
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Type, Union


class CobraClientError(Exception):
    """Base class of every error raised by ``cobra_ppm_client``."""

    def __init__(self, message: str, *, request_id: Optional[str] = None) -> None:
        super().__init__(message)
        self.message = message
        self.request_id = request_id


class TransportError(CobraClientError):
    """The request got no answer from the server (connection refused, reset, bad protocol).

    ``connect`` is true when the connection could not be made at all, so the server
    certainly did not see the request (those are retried).
    """

    def __init__(
        self, message: str, *, connect: bool = False, request_id: Optional[str] = None
    ) -> None:
        super().__init__(message, request_id=request_id)
        self.connect = connect


class ApiError(CobraClientError):
    """The server answered with an error.

    ``code`` is the error body's machine-readable code (e.g. ``"invalid_argument"``),
    ``message`` its human text, ``field`` the offending request field when it names
    one, ``status`` the HTTP status (REST) or the gRPC status name (gRPC).
    """

    default_code = "error"

    def __init__(
        self,
        message: str,
        *,
        code: Optional[str] = None,
        field: Optional[str] = None,
        status: Optional[Union[int, str]] = None,
        request_id: Optional[str] = None,
    ) -> None:
        super().__init__(message, request_id=request_id)
        self.code = code or self.default_code
        self.field = field
        self.status = status

    def __str__(self) -> str:
        return f"{self.code}: {self.message}"

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.message!r}, code={self.code!r}, "
            f"field={self.field!r}, status={self.status!r})"
        )


class InvalidArgument(ApiError, ValueError):
    """The request was rejected as invalid; ``field`` names the field (e.g. ``samples``)."""

    default_code = "invalid_argument"


class Unauthenticated(ApiError):
    """Missing or wrong API key (the server has authentication on)."""

    default_code = "unauthenticated"


class PayloadTooLarge(ApiError):
    """The request body is larger than the server accepts."""

    default_code = "payload_too_large"


class Overloaded(ApiError):
    """The server's queue is full; ``retry_after`` (seconds) says when to try again."""

    default_code = "overloaded"

    def __init__(self, message: str, *, retry_after: Optional[float] = None, **kwargs: Any) -> None:
        super().__init__(message, **kwargs)
        self.retry_after = retry_after


class Unavailable(ApiError):
    """The server is not ready (starting up) or draining; another replica may answer."""

    default_code = "unavailable"

    def __init__(self, message: str, *, retry_after: Optional[float] = None, **kwargs: Any) -> None:
        super().__init__(message, **kwargs)
        self.retry_after = retry_after


class DeadlineExceeded(ApiError):
    """The call's deadline passed before the answer was ready (on the server or here)."""

    default_code = "deadline_exceeded"


class ServerError(ApiError):
    """An unexpected server error (HTTP 500 / gRPC INTERNAL): a bug worth reporting."""

    default_code = "internal"


# ---------------------------------------------------------------------------
# mapping from the wire

HTTP_STATUS_ERRORS: Dict[int, Type[ApiError]] = {
    400: InvalidArgument,
    401: Unauthenticated,
    413: PayloadTooLarge,
    422: InvalidArgument,
    429: Overloaded,
    503: Unavailable,
    504: DeadlineExceeded,
}

GRPC_STATUS_ERRORS: Dict[str, Type[ApiError]] = {
    "INVALID_ARGUMENT": InvalidArgument,
    "UNAUTHENTICATED": Unauthenticated,
    "RESOURCE_EXHAUSTED": Overloaded,  # PayloadTooLarge when cobra-code says so
    "UNAVAILABLE": Unavailable,
    "DEADLINE_EXCEEDED": DeadlineExceeded,
}

# error-body codes that pick a class more precisely than the status alone
_CODE_ERRORS: Dict[str, Type[ApiError]] = {
    "payload_too_large": PayloadTooLarge,
    "overloaded": Overloaded,
}


def parse_retry_after(value: Optional[str]) -> Optional[float]:
    """Seconds from a ``Retry-After`` value (delta-seconds form); None if absent or not a number."""
    if value is None:
        return None
    try:
        seconds = float(value.strip())
    except ValueError:
        return None  # the HTTP-date form: not sent by this server
    return max(0.0, seconds) if seconds == seconds else None  # NaN is not a delay


def error_from_http(
    status: int,
    body: Any,
    *,
    text: str = "",
    retry_after: Optional[str] = None,
    request_id: Optional[str] = None,
) -> ApiError:
    """The exception for an HTTP error response with the SPEC §6 body (or any other body)."""
    code: Optional[str] = None
    field: Optional[str] = None
    message = text.strip() or f"HTTP {status}"
    error = body.get("error") if isinstance(body, Mapping) else None
    if isinstance(error, Mapping):
        code = str(error["code"]) if error.get("code") is not None else None
        message = str(error.get("message", message))
        field = str(error["field"]) if error.get("field") is not None else None
    cls = HTTP_STATUS_ERRORS.get(status, ServerError)
    if cls is Overloaded and code in _CODE_ERRORS:
        cls = _CODE_ERRORS[code]
    kwargs: Dict[str, Any] = {
        "code": code,
        "field": field,
        "status": status,
        "request_id": request_id,
    }
    if cls in (Overloaded, Unavailable):
        kwargs["retry_after"] = parse_retry_after(retry_after)
    return cls(message, **kwargs)


def error_from_grpc(
    status_name: str,
    details: Optional[str],
    metadata: Optional[Mapping[str, str]] = None,
    *,
    request_id: Optional[str] = None,
) -> ApiError:
    """The exception for a gRPC status, using trailing metadata ``cobra-code``/``cobra-field``."""
    metadata = metadata or {}
    code = metadata.get("cobra-code")
    field = metadata.get("cobra-field")
    cls = GRPC_STATUS_ERRORS.get(status_name, ServerError)
    if code in _CODE_ERRORS and status_name == "RESOURCE_EXHAUSTED":
        cls = _CODE_ERRORS[code]
    kwargs: Dict[str, Any] = {
        "code": code,
        "field": field,
        "status": status_name,
        "request_id": request_id,
    }
    if cls in (Overloaded, Unavailable):
        kwargs["retry_after"] = parse_retry_after(metadata.get("retry-after"))
    return cls(details or status_name, **kwargs)


__all__ = [
    "GRPC_STATUS_ERRORS",
    "HTTP_STATUS_ERRORS",
    "ApiError",
    "CobraClientError",
    "DeadlineExceeded",
    "InvalidArgument",
    "Overloaded",
    "PayloadTooLarge",
    "ServerError",
    "TransportError",
    "Unauthenticated",
    "Unavailable",
    "error_from_grpc",
    "error_from_http",
    "parse_retry_after",
]
