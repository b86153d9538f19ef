"""``cobra-ppm serve``: the service on REST and gRPC (flags win over COBRA_ env vars)."""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run the inference service (REST + gRPC over a worker pool)",
        description="Run the service. Every setting also reads a COBRA_<NAME> environment "
        "variable; flags win.",
    )
    parser.add_argument("--host", help="bind address (COBRA_HOST, default 127.0.0.1)")
    parser.add_argument("--http-port", type=int, help="REST port (COBRA_HTTP_PORT, 8000; 0 = any)")
    parser.add_argument("--grpc-port", type=int, help="gRPC port (COBRA_GRPC_PORT, 50051)")
    parser.add_argument("--workers", type=int, help="worker processes (COBRA_WORKERS, cores)")
    parser.add_argument("--mode", choices=("fast", "reference"), help="computation (COBRA_MODE)")
    parser.add_argument("--log-level", help="debug, info, warning (COBRA_LOG_LEVEL)")
    parser.add_argument("--ready-file", help="write {http_port, grpc_port, pid} here when ready")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import asyncio

    from cobra_ppm.server.startup import without_gc

    with without_gc():  # the imports are most of the start (server/startup.py)
        from cobra_ppm.server.app import serve
        from cobra_ppm.server.settings import Settings

    overrides = {
        key: value
        for key, value in {
            "host": args.host,
            "http_port": args.http_port,
            "grpc_port": args.grpc_port,
            "workers": args.workers,
            "mode": args.mode,
            "log_level": args.log_level,
        }.items()
        if value is not None
    }
    settings = Settings(**overrides)
    return asyncio.run(serve(settings, args.ready_file))
