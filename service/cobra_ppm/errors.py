"""The one exception hierarchy of COBRA-PPM.

Every error the core or the service raises on purpose is a :class:`CobraError`.
``server/status.py`` maps each class once to an HTTP status and once to a gRPC
status code; a test checks that every class below has both mappings.

    CobraError
    ├── InvalidInput            422 / INVALID_ARGUMENT   (names the offending field)
    ├── Unauthenticated         401 / UNAUTHENTICATED
    ├── PayloadTooLarge         413 / RESOURCE_EXHAUSTED
    ├── Overloaded              429 / RESOURCE_EXHAUSTED (carries retry_after seconds)
    ├── Unavailable             503 / UNAVAILABLE
    │   ├── NotReady            (pool not started, or draining)
    │   └── WorkerCrashed       (a worker died twice on the same job)
    └── DeadlineExceeded        504 / DEADLINE_EXCEEDED

Every class pickles the same way (:meth:`CobraError.__reduce__`), whatever its
``__init__`` takes: that is how a worker process hands a domain error to the
server, as the very class it raised.

This module imports nothing but the standard library: the client and the core
both depend on it being light.
"""

from __future__ import annotations

from typing import Any


def _rebuild(cls: type[CobraError], message: str, state: dict[str, Any]) -> CobraError:
    """The inverse of :meth:`CobraError.__reduce__`: no ``__init__`` call, same fields."""
    error = cls.__new__(cls)
    Exception.__init__(error, message)
    error.__dict__.update(state)
    return error


class CobraError(Exception):
    """Base class of every deliberate COBRA-PPM error."""

    code: str = "error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def to_body(self) -> dict[str, dict[str, str]]:
        """The wire error body of SPEC §6: ``{"error": {"code", "message", "field"?}}``."""
        error: dict[str, str] = {"code": self.code, "message": self.message}
        if self.field is not None:
            error["field"] = self.field
        return {"error": error}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.message!r}, field={self.field!r})"

    def __reduce__(self) -> tuple[Any, tuple[type[CobraError], str, dict[str, Any]]]:
        # pickle rebuilds an exception as cls(*args): InvalidInput(message) fails (its
        # __init__ wants the field first) and Overloaded would lose its retry_after, so
        # every class travels as its class, message and attributes instead
        return (_rebuild, (type(self), self.message, dict(self.__dict__)))


class InvalidInput(CobraError, ValueError):
    """A request field is missing, malformed or out of range; ``field`` names it."""

    code = "invalid_argument"

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}", field=field)
        self.reason = message


class Unauthenticated(CobraError):
    """Missing or wrong credentials while authentication is on."""

    code = "unauthenticated"


class PayloadTooLarge(CobraError):
    """The request body exceeds the configured maximum."""

    code = "payload_too_large"


class Overloaded(CobraError):
    """The admission queue is full; try again after ``retry_after`` seconds."""

    code = "overloaded"

    def __init__(self, message: str, *, retry_after: float = 1.0) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class Unavailable(CobraError):
    """The service cannot take the request now."""

    code = "unavailable"


class NotReady(Unavailable):
    """The worker pool is not up yet, or the server is draining."""

    code = "not_ready"


class WorkerCrashed(Unavailable):
    """A worker process died while computing the request, and the retry failed too."""

    code = "worker_crashed"


class DeadlineExceeded(CobraError):
    """The request's deadline passed before the answer was ready."""

    code = "deadline_exceeded"


def all_error_classes() -> list[type[CobraError]]:
    """Every class of the hierarchy, base included (used to check the transport maps)."""
    seen: list[type[CobraError]] = []
    stack: list[type[CobraError]] = [CobraError]
    while stack:
        cls = stack.pop()
        if cls not in seen:
            seen.append(cls)
            stack.extend(cls.__subclasses__())
    return seen
