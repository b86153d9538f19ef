"""Python client for the COBRA-PPM inference service (REST and gRPC, sync and async).

Light by design: it needs only httpx, grpcio and protobuf (no torch, pyro or
pybullet), so it runs on a robot's computer or in a notebook.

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
See ``docs/client.md`` for the whole guide.
"""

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
from cobra_ppm_client.grpc_client import AsyncGrpcClient, GrpcClient
from cobra_ppm_client.http_client import AsyncHttpClient, HttpClient
from cobra_ppm_client.models import (
    Action,
    Block,
    NextBestActionRequest,
    NextBestActionResult,
    Noise,
    PositionPrior,
    SampleDetail,
    StabilityRequest,
    StabilityResult,
    Tower,
)
from cobra_ppm_client.retry import RetryPolicy

__version__ = "0.1.0"

__all__ = [
    "Action",
    "ApiError",
    "AsyncGrpcClient",
    "AsyncHttpClient",
    "Block",
    "CobraClientError",
    "DeadlineExceeded",
    "GrpcClient",
    "HttpClient",
    "InvalidArgument",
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
    "Tower",
    "TransportError",
    "Unauthenticated",
    "Unavailable",
]
