"""Python client for the COBRA-PPM inference service (REST and gRPC, sync and async).

Light by design: the REST clients need only httpx; the gRPC clients come with the
``[grpc]`` extra (grpcio, protobuf; ``pip install 'cobra-ppm-client[grpc]'``). It runs
on Python 3.8 and later (ROS Noetic's, ROS 2 Humble's), on a robot's computer or in
a notebook, and imports nothing of the server.

Quickstart (a server running with ``cobra-ppm serve``)::

    from cobra_ppm_client import HttpClient, GrpcClient, RetryPolicy, InvalidArgument

    tower = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.01, 0.0, 0.1125]}]}

    with HttpClient("http://127.0.0.1:8000", timeout=60.0) as client:
        stability = client.stability(tower, samples=50, seed=1)
        print(f"P(stable) = {stability.p_stable:.2f}  (ESS {stability.ess:.0f})")
        choice = client.next_best_action(tower, grid=(3, 3), samples=20, seed=1)
        print(f"place at x={choice.action.x:.4f} y={choice.action.y:.4f}")

    with GrpcClient("127.0.0.1:50051", retry=RetryPolicy(max_attempts=5)) as client:
        try:
            client.stability(tower, samples=0)
        except InvalidArgument as error:
            print(error.field, error.message)  # samples ...

The same seed gives the same numbers over REST, gRPC and the server's Python API.
Every client is a :class:`Client` (or :class:`AsyncClient`) over a transport
(:mod:`cobra_ppm_client.transports`); ``HttpClient(url)`` is
``Client(HttpTransport(url))``. See ``docs/client.md`` for the whole guide.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

from cobra_ppm_client.client import AsyncClient, Client
from cobra_ppm_client.errors import (
    ApiError,
    CobraClientError,
    DeadlineExceeded,
    InvalidArgument,
    Overloaded,
    PayloadTooLarge,
    ServerError,
    TransportError,
    Unauthenticated,
    Unavailable,
)
from cobra_ppm_client.http_client import AsyncHttpClient, HttpClient
from cobra_ppm_client.models import (
    Action,
    Block,
    CounterfactualRequest,
    CounterfactualResult,
    NextBestActionRequest,
    NextBestActionResult,
    Noise,
    PositionPrior,
    SampleDetail,
    StabilityRequest,
    StabilityResult,
    Support,
    Tower,
)
from cobra_ppm_client.retry import RetryPolicy
from cobra_ppm_client.transports import (
    AsyncHttpTransport,
    AsyncMockTransport,
    HttpTransport,
    MockTransport,
)

__version__ = "0.1.0"

# Names that need the [grpc] extra, imported on first use so that an HTTP-only
# install imports without grpcio.
_GRPC_NAMES = {
    "GrpcClient": "cobra_ppm_client.grpc_client",
    "AsyncGrpcClient": "cobra_ppm_client.grpc_client",
    "GrpcTransport": "cobra_ppm_client.transports.grpc",
    "AsyncGrpcTransport": "cobra_ppm_client.transports.grpc",
}


def _grpc_extra(module: str) -> ModuleType:
    """Import ``module`` (which needs grpcio and protobuf) or say which extra brings them."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if exc.name not in ("grpc", "google", "google.protobuf"):
            raise
        raise ImportError(
            f"{module} needs grpcio and protobuf: pip install 'cobra-ppm-client[grpc]' ({exc})",
            name=exc.name,
        ) from exc


def __getattr__(name: str) -> Any:
    if name in _GRPC_NAMES:
        return getattr(_grpc_extra(_GRPC_NAMES[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "Action",
    "ApiError",
    "AsyncClient",
    "AsyncGrpcClient",
    "AsyncGrpcTransport",
    "AsyncHttpClient",
    "AsyncHttpTransport",
    "AsyncMockTransport",
    "Block",
    "Client",
    "CobraClientError",
    "CounterfactualRequest",
    "CounterfactualResult",
    "DeadlineExceeded",
    "GrpcClient",
    "GrpcTransport",
    "HttpClient",
    "HttpTransport",
    "InvalidArgument",
    "MockTransport",
    "NextBestActionRequest",
    "NextBestActionResult",
    "Noise",
    "Overloaded",
    "PayloadTooLarge",
    "PositionPrior",
    "RetryPolicy",
    "SampleDetail",
    "ServerError",
    "StabilityRequest",
    "StabilityResult",
    "Support",
    "Tower",
    "TransportError",
    "Unauthenticated",
    "Unavailable",
]
