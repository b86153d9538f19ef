"""Start ``cobra-ppm serve`` as a subprocess on loopback: the one launcher of tests and benches.

Ports are 0 unless given (the server picks free ones and writes them to its ready
file); stdout and stderr go to a log file in a fresh temporary folder. Tests that
do not need a separate process (signals, exit codes, a crash of the whole server)
call :func:`cobra_ppm.server.app.create_servers` in-process instead.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Coroutine, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


@dataclass
class LiveServer:
    process: subprocess.Popen[bytes]
    http_port: int
    grpc_port: int
    log_path: Path
    start_to_ready_s: float = 0.0

    @property
    def http_url(self) -> str:
        return f"http://127.0.0.1:{self.http_port}"

    @property
    def grpc_target(self) -> str:
        return f"127.0.0.1:{self.grpc_port}"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 30.0) -> int:
        """SIGTERM (the server drains), a kill after ``timeout``; the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                return self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5)
                raise
        return int(self.process.returncode)


def start_server(
    workers: int = 1,
    env: dict[str, str] | None = None,
    *,
    args: Sequence[str] = (),
    command: Sequence[str] | None = None,
    http_port: int = 0,
    wait: bool = True,
    timeout: float = 180.0,
    folder: Path | None = None,
) -> LiveServer:
    """Start the server; wait for its ready file unless told not to.

    ``command`` replaces ``python -m cobra_ppm serve`` (the image's entry command,
    say); ``args`` are more CLI flags; ``env`` is added to this process's environment.
    """
    folder = folder or Path(tempfile.mkdtemp(prefix="cobra-server-"))
    ready = folder / "ready.json"
    log_path = folder / "server.log"
    argv = [
        *(command or [sys.executable, "-m", "cobra_ppm", "serve", "--host", "127.0.0.1"]),
        "--http-port",
        str(http_port),
        "--grpc-port",
        "0",
        "--workers",
        str(workers),
        "--ready-file",
        str(ready),
        *args,
    ]
    full_env = {**os.environ, "COBRA_LOG_LEVEL": "info", **(env or {})}
    started = time.monotonic()
    with log_path.open("wb") as log_file:
        process = subprocess.Popen(argv, stdout=log_file, stderr=subprocess.STDOUT, env=full_env)
    server = LiveServer(process, http_port, 0, log_path)
    if not wait:
        return server
    deadline = started + timeout
    while True:
        if process.poll() is not None:
            raise RuntimeError(f"server exited with {process.returncode}:\n{server.log()[-4000:]}")
        if ready.exists():
            try:
                ports = json.loads(ready.read_text())
                break
            except json.JSONDecodeError:
                pass  # written but not flushed yet
        if time.monotonic() > deadline:
            process.kill()
            process.wait(5)
            raise RuntimeError(f"server not ready in {timeout} s:\n{server.log()[-4000:]}")
        time.sleep(0.05)
    server.http_port, server.grpc_port = ports["http_port"], ports["grpc_port"]
    server.start_to_ready_s = time.monotonic() - started
    return server


@contextmanager
def running_server(
    workers: int = 1, env: dict[str, str] | None = None, **kwargs: Any
) -> Iterator[LiveServer]:
    """:func:`start_server` as a context manager that stops the server on the way out."""
    server = start_server(workers, env, **kwargs)
    try:
        yield server
    finally:
        with contextlib.suppress(subprocess.TimeoutExpired):  # stop() killed it
            server.stop(60)


@dataclass
class InProcessServer:
    """A server running on a loop in a thread of this process (see :func:`in_process`)."""

    running: Any  # cobra_ppm.server.app.Running
    loop: asyncio.AbstractEventLoop

    @property
    def service(self) -> Any:
        return self.running.service

    @property
    def http_url(self) -> str:
        return f"http://127.0.0.1:{self.running.http_port}"

    @property
    def grpc_target(self) -> str:
        return f"127.0.0.1:{self.running.grpc_port}"

    def run(self, coro: Coroutine[Any, Any, T], timeout: float = 60.0) -> T:
        """Run ``coro`` on the server's loop and return its result."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def call(self, fn: Callable[[], T], timeout: float = 60.0) -> T:
        """Call ``fn`` on the server's loop (to read state between two of its steps)."""

        async def call() -> T:
            return fn()

        return self.run(call(), timeout)


@contextmanager
def in_process(settings: Any) -> Iterator[InProcessServer]:
    """:func:`~cobra_ppm.server.app.create_servers` on a loop in a thread of this process.

    For tests that need a real server but not a separate process: blocking clients
    (httpx, grpc) call it from the test's thread.
    """
    from cobra_ppm.server.app import create_servers

    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, name="cobra-in-process", daemon=True)
    thread.start()
    server = InProcessServer(None, loop)
    try:
        server.running = server.run(create_servers(settings), 180)
        yield server
    finally:
        if server.running is not None:
            server.run(server.running.shutdown(10.0))
        loop.call_soon_threadsafe(loop.stop)
        thread.join(10)
        loop.close()
