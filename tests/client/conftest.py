"""Fixtures for the client tests: a real local server, started once per session.

``server`` is the session fixture ``live_server`` of ``tests/conftest.py`` when that
exists; otherwise this module starts ``cobra-ppm serve`` itself the same way
(port 0 for both transports, one worker, a ready file that reports the ports).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

STARTUP_TIMEOUT_SECONDS = 180.0


@dataclass
class LocalServer:
    http_url: str
    grpc_target: str
    process: subprocess.Popen[bytes]


def start_server(
    tmp_dir: Path,
    *,
    extra_args: tuple[str, ...] = (),
    env: dict[str, str] | None = None,
    command: list[str] | None = None,
) -> LocalServer:
    """Start ``cobra-ppm serve`` on free ports and wait for its ready file."""
    ready_file = tmp_dir / "ready.json"
    log_path = tmp_dir / "server.log"
    argv = command or [sys.executable, "-m", "cobra_ppm", "serve", "--host", "127.0.0.1"]
    argv = [
        *argv,
        "--http-port",
        "0",
        "--grpc-port",
        "0",
        "--workers",
        "1",
        "--ready-file",
        str(ready_file),
        *extra_args,
    ]
    with log_path.open("wb") as log:
        process = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})}
        )
    end = time.monotonic() + STARTUP_TIMEOUT_SECONDS
    while time.monotonic() < end:
        if process.poll() is not None:
            raise RuntimeError(
                f"server exited with {process.returncode}:\n{log_path.read_text()[-4000:]}"
            )
        if ready_file.exists():
            try:
                ports = json.loads(ready_file.read_text())
            except json.JSONDecodeError:
                ports = None  # written but not flushed yet
            if ports:
                return LocalServer(
                    http_url=f"http://127.0.0.1:{ports['http_port']}",
                    grpc_target=f"127.0.0.1:{ports['grpc_port']}",
                    process=process,
                )
        time.sleep(0.1)
    stop_server(process)
    raise RuntimeError(f"server not ready in {STARTUP_TIMEOUT_SECONDS} s:\n{log_path.read_text()}")


def stop_server(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=40)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.fixture(scope="session")
def _own_live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalServer]:
    server = start_server(tmp_path_factory.mktemp("cobra-server"))
    try:
        yield server
    finally:
        stop_server(server.process)


@pytest.fixture(scope="session")
def server(request: pytest.FixtureRequest) -> Any:
    """A running server with ``.http_url`` and ``.grpc_target``."""
    try:
        return request.getfixturevalue("live_server")
    except pytest.FixtureLookupError:
        return request.getfixturevalue("_own_live_server")


@pytest.fixture(scope="session")
def reasoner() -> Any:
    """The server's Python API, in this process, for "same numbers" comparisons."""
    from cobra_ppm.core.reasoner import Reasoner

    return Reasoner()
