"""Client calls that another thread can wait for and cancel: an asyncio loop in a thread.

rospy runs each service request and actionlib runs each goal in a thread of its own,
and a goal must be cancellable while its query is under way. The blocking clients
cannot be interrupted, so the bridge uses the client library's asynchronous ones on
one event loop (:class:`CallLoop`); cancelling a :class:`PendingCall` cancels its task,
which closes the HTTP connection or cancels the gRPC call, and the server then stops
the computation (docs/reliability.md, "Deadlines").

    >>> import asyncio
    >>> with CallLoop() as loop:
    ...     call = loop.submit(asyncio.sleep(10))
    ...     call.cancel(wait=1.0)
    True
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
from typing import Any, Awaitable, Callable, TypeVar

T = TypeVar("T")


class PendingCall:
    """A coroutine running as a task on a :class:`CallLoop`, seen from another thread."""

    def __init__(self, loop: asyncio.AbstractEventLoop, work: Awaitable[Any]) -> None:
        self._loop = loop
        self._finished = threading.Event()

        async def start() -> asyncio.Future[Any]:
            task = asyncio.ensure_future(work)
            # also runs for a task cancelled before it started
            task.add_done_callback(lambda _: self._finished.set())
            return task

        self._task = asyncio.run_coroutine_threadsafe(start(), loop).result()

    def wait(self, seconds: float) -> bool:
        """Wait up to ``seconds`` for the call to end; True when it has."""
        return self._finished.wait(seconds)

    def done(self) -> bool:
        return self._finished.is_set()

    def result(self) -> Any:
        """The call's answer, or its exception raised (call once it has ended)."""
        if not self._finished.is_set():
            raise RuntimeError("the call has not ended")
        return self._task.result()

    def cancel(self, wait: float = 2.0) -> bool:
        """Cancel the call and wait up to ``wait`` s for it to unwind; True when it has.

        When this returns True the client has closed its request (connection or RPC),
        so the server has been told.
        """
        self._loop.call_soon_threadsafe(self._task.cancel)
        return self._finished.wait(wait)


class CallLoop:
    """One asyncio event loop in a daemon thread; ``close()`` is safe twice."""

    def __init__(self) -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(
            target=self._loop.run_forever, name="cobra-call-loop", daemon=True
        )
        self._thread.start()

    def __enter__(self) -> CallLoop:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def submit(self, work: Awaitable[Any]) -> PendingCall:
        """Start ``work`` (a coroutine) on the loop."""
        if self._loop.is_closed():
            raise RuntimeError("the call loop is closed")
        return PendingCall(self._loop, work)

    def run(self, make: Callable[[], Awaitable[T]], timeout: float | None = None) -> T:
        """Run ``make()`` on the loop and wait for its answer (for set-up and tear-down)."""

        async def call() -> T:
            return await make()

        future: concurrent.futures.Future[T] = asyncio.run_coroutine_threadsafe(call(), self._loop)
        return future.result(timeout)

    def close(self) -> None:
        if self._loop.is_closed():
            return
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5.0)
        self._loop.close()
