"""Assembles the server: one process, REST and gRPC side by side over one worker pool.

``create_servers(settings)`` starts everything on the running loop and returns the
bound ports (port 0 picks free ones, for tests); ``serve(settings)`` runs until
SIGTERM/SIGINT, then drains: readiness turns false, new requests get
503/UNAVAILABLE, admitted ones finish, workers exit, and the process exits 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import signal
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import grpc
import uvicorn
from grpc_health.v1 import health, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from cobra_ppm.server.grpc_service import SERVICE_NAME, ApiKeyInterceptor, CobraServicer
from cobra_ppm.server.health import ReadinessHealth
from cobra_ppm.server.logging import configure_logging
from cobra_ppm.server.metrics import Metrics
from cobra_ppm.server.pool import PoolHooks, WorkerPool
from cobra_ppm.server.rest import create_app
from cobra_ppm.server.service import InferenceService
from cobra_ppm.server.settings import Settings

log = logging.getLogger("cobra_ppm.server")


class _QuietServer(uvicorn.Server):
    """uvicorn without its own signal handling: the drain below owns the signals."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        yield


@dataclass
class Running:
    settings: Settings
    service: InferenceService
    http: _QuietServer
    http_task: asyncio.Task[None]
    grpc_server: grpc.aio.Server
    health: ReadinessHealth
    http_port: int
    grpc_port: int
    started_s: float
    stopped: asyncio.Future[bool] | None = None

    async def shutdown(self, drain_timeout: float) -> bool:
        """Drain and stop everything; True when every admitted request finished.

        A second call waits for the first one's result.
        """
        if self.stopped is not None:
            return await asyncio.shield(self.stopped)
        self.stopped = asyncio.get_running_loop().create_future()
        drained = await self._shutdown(drain_timeout)
        self.stopped.set_result(drained)
        return drained

    async def _shutdown(self, drain_timeout: float) -> bool:
        self.service.admission.draining = True  # readiness is false from here on
        await self.health.sync()
        drained = await self.service.drain(drain_timeout)
        await self.grpc_server.stop(grace=1.0)
        self.http.should_exit = True
        with contextlib.suppress(asyncio.CancelledError):
            await asyncio.wait_for(self.http_task, 10.0)
        await self.service.pool.stop()
        return drained


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto=IPPROTO_TCP matters: asyncio sets TCP_NODELAY on accepted connections only
    # when the socket says it is TCP. Without it, Nagle holds a response's body back
    # until the client's delayed ACK (~40 ms added to every keep-alive request).
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.setblocking(False)
    return sock


def _grpc_credentials(settings: Settings) -> grpc.ServerCredentials | None:
    if not settings.tls_enabled:
        return None
    assert settings.tls_cert is not None and settings.tls_key is not None
    return grpc.ssl_server_credentials(
        [(Path(settings.tls_key).read_bytes(), Path(settings.tls_cert).read_bytes())]
    )


def grpc_options(settings: Settings) -> list[tuple[str, int]]:
    """Channel arguments of the gRPC server: message size, and keepalive for robots.

    The server pings an idle connection every ``grpc_keepalive_time_s`` so a NAT or a
    Wi-Fi access point does not silently drop it, and closes it when a ping goes
    unanswered for ``grpc_keepalive_timeout_s``. Clients may ping too (their own
    keepalive), down to one ping per ``grpc_min_client_ping_interval_s``, also
    between calls; faster pings get the connection closed (GOAWAY
    ``too_many_pings``), so a client's keepalive time must not be below that.
    """
    return [
        ("grpc.max_receive_message_length", settings.max_body_bytes),
        ("grpc.so_reuseport", 0),
        ("grpc.keepalive_time_ms", int(settings.grpc_keepalive_time_s * 1000)),
        ("grpc.keepalive_timeout_ms", int(settings.grpc_keepalive_timeout_s * 1000)),
        ("grpc.keepalive_permit_without_calls", 1),
        (
            "grpc.http2.min_ping_interval_without_data_ms",
            int(settings.grpc_min_client_ping_interval_s * 1000),
        ),
        ("grpc.http2.max_pings_without_data", 0),
        ("grpc.http2.max_ping_strikes", 2),
    ]


async def create_servers(settings: Settings) -> Running:
    """Start the pool, then REST and gRPC; return once everything answers."""
    started = time.monotonic()
    metrics = Metrics()
    metrics.workers.set(settings.workers)
    health_servicer: ReadinessHealth | None = None

    def on_busy_change(busy: int, total: int) -> None:
        metrics.workers_busy.set(busy)
        metrics.workers_alive.set(pool.alive)
        if health_servicer is not None:
            health_servicer.changed()  # a worker came or went: readiness may differ

    pool = WorkerPool(
        settings,
        PoolHooks(
            on_restart=metrics.restarts.inc,
            on_busy_change=on_busy_change,
            on_drop=metrics.jobs_dropped.inc,
        ),
    )
    service = InferenceService(settings, pool, metrics)

    grpc_server = grpc.aio.server(
        interceptors=[ApiKeyInterceptor(settings.api_keys, metrics)],
        options=grpc_options(settings),
    )
    grpc_server.add_generic_rpc_handlers((CobraServicer(service).handler(),))
    health_servicer = ReadinessHealth(lambda: service.readiness()[0], (SERVICE_NAME,))
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, grpc_server)
    reflection.enable_server_reflection(
        (SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), grpc_server
    )
    address = f"{settings.host}:{settings.grpc_port}"
    credentials = _grpc_credentials(settings)
    grpc_port = (
        grpc_server.add_secure_port(address, credentials)
        if credentials
        else grpc_server.add_insecure_port(address)
    )
    await health_servicer.sync()  # NOT_SERVING until every worker is up
    await grpc_server.start()

    # REST answers /healthz and a 503 /readyz while the pool starts
    sock = _bind(settings.host, settings.http_port)
    config = uvicorn.Config(
        create_app(service),
        log_config=None,
        access_log=False,
        lifespan="off",
        timeout_graceful_shutdown=5,
        ssl_certfile=settings.tls_cert,
        ssl_keyfile=settings.tls_key,
    )
    http = _QuietServer(config)
    http_task = asyncio.ensure_future(http.serve(sockets=[sock]))
    while not http.started:
        if http_task.done():
            http_task.result()
        await asyncio.sleep(0.01)

    await pool.start()
    running = Running(
        settings,
        service,
        http,
        http_task,
        grpc_server,
        health_servicer,
        sock.getsockname()[1],
        grpc_port,
        time.monotonic() - started,
    )
    await health_servicer.sync()
    return running


async def serve(settings: Settings, ready_file: str | None = None) -> int:
    configure_logging(settings.log_level)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    running = await create_servers(settings)
    log.info(
        "ready",
        extra={
            "http_port": running.http_port,
            "grpc_port": running.grpc_port,
            "workers": settings.workers,
            "start_s": round(running.started_s, 3),
            "host": settings.host,
        },
    )
    if ready_file:
        tmp = Path(ready_file + ".tmp")
        tmp.write_text(
            json.dumps(
                {
                    "http_port": running.http_port,
                    "grpc_port": running.grpc_port,
                    "pid": os.getpid(),
                    "start_s": running.started_s,
                }
            )
        )
        tmp.replace(ready_file)
    await stop.wait()
    log.info("draining", extra={"inflight": running.service.inflight})
    drained = await running.shutdown(settings.drain_timeout_s)
    log.info("stopped", extra={"drained": drained})
    return 0
