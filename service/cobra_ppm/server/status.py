"""The one table mapping each domain error to an HTTP status and a gRPC status code.

Lookup walks the class's MRO, so a subclass without its own row inherits its
parent's; a test checks that every class of the hierarchy resolves to both.
"""

from __future__ import annotations

import grpc

from cobra_ppm.errors import (
    CobraError,
    DeadlineExceeded,
    InvalidInput,
    NotReady,
    Overloaded,
    PayloadTooLarge,
    Unauthenticated,
    Unavailable,
    WorkerCrashed,
)

STATUS: dict[type[CobraError], tuple[int, grpc.StatusCode]] = {
    InvalidInput: (422, grpc.StatusCode.INVALID_ARGUMENT),
    Unauthenticated: (401, grpc.StatusCode.UNAUTHENTICATED),
    PayloadTooLarge: (413, grpc.StatusCode.RESOURCE_EXHAUSTED),
    Overloaded: (429, grpc.StatusCode.RESOURCE_EXHAUSTED),
    Unavailable: (503, grpc.StatusCode.UNAVAILABLE),
    NotReady: (503, grpc.StatusCode.UNAVAILABLE),
    WorkerCrashed: (503, grpc.StatusCode.UNAVAILABLE),
    DeadlineExceeded: (504, grpc.StatusCode.DEADLINE_EXCEEDED),
    CobraError: (500, grpc.StatusCode.INTERNAL),
}


def _row(error: CobraError | type[CobraError]) -> tuple[int, grpc.StatusCode]:
    cls = error if isinstance(error, type) else type(error)
    for klass in cls.__mro__:
        if klass in STATUS:
            return STATUS[klass]
    raise KeyError(cls)


def http_status(error: CobraError | type[CobraError]) -> int:
    return _row(error)[0]


def grpc_status(error: CobraError | type[CobraError]) -> grpc.StatusCode:
    return _row(error)[1]
