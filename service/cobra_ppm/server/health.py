"""gRPC health (``grpc.health.v1``) that says what ``/readyz`` says, at every moment.

Both read :meth:`InferenceService.readiness`: SERVING when every worker is up and
the server is not draining, NOT_SERVING otherwise. ``Check`` reads it on each call;
``Watch`` streams the changes, which the pool and the drain announce through
:meth:`ReadinessHealth.changed`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from grpc_health.v1 import health, health_pb2

SERVING = health_pb2.HealthCheckResponse.SERVING
NOT_SERVING = health_pb2.HealthCheckResponse.NOT_SERVING


class ReadinessHealth(health.aio.HealthServicer):
    """The standard servicer, its status kept equal to ``readiness()``."""

    def __init__(self, readiness: Callable[[], bool], services: tuple[str, ...]) -> None:
        super().__init__()
        self._readiness = readiness
        self._services = ("", *services)
        self._lock = asyncio.Lock()
        self._status: Any = None
        self._pending: set[asyncio.Task[None]] = set()

    async def sync(self) -> None:
        """Set every service's status from ``readiness()`` now."""
        async with self._lock:  # serialised: the last sync to run reads the latest state
            status = SERVING if self._readiness() else NOT_SERVING
            if status == self._status:
                return
            self._status = status
            for name in self._services:
                await self.set(name, status)

    def changed(self) -> None:
        """Readiness may have changed (called from synchronous pool code)."""
        try:
            task = asyncio.get_running_loop().create_task(self.sync())
        except RuntimeError:  # no loop: the pool is being torn down
            return
        self._pending.add(task)
        task.add_done_callback(self._pending.discard)

    async def Check(self, request: Any, context: Any) -> Any:
        await self.sync()
        return await super().Check(request, context)

    async def Watch(self, request: Any, context: Any) -> None:
        await self.sync()
        await super().Watch(request, context)
