"""Transports: how one attempt of a call reaches the server (see :mod:`.base`).

:class:`HttpTransport` / :class:`AsyncHttpTransport` (httpx, always installed),
:class:`GrpcTransport` / :class:`AsyncGrpcTransport` (the ``[grpc]`` extra; imported on
first use), :class:`MockTransport` / :class:`AsyncMockTransport` (no network, for tests).
"""

from __future__ import annotations

from typing import Any

from cobra_ppm_client.transports.base import METHODS, AsyncTransport, Transport
from cobra_ppm_client.transports.http import AsyncHttpTransport, HttpTransport
from cobra_ppm_client.transports.mock import AsyncMockTransport, MockTransport

_GRPC = ("GrpcTransport", "AsyncGrpcTransport")


def __getattr__(name: str) -> Any:
    if name in _GRPC:
        from cobra_ppm_client import _grpc_extra

        return getattr(_grpc_extra("cobra_ppm_client.transports.grpc"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "METHODS",
    "AsyncGrpcTransport",
    "AsyncHttpTransport",
    "AsyncMockTransport",
    "AsyncTransport",
    "GrpcTransport",
    "HttpTransport",
    "MockTransport",
    "Transport",
]
