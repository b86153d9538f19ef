"""Shared fixtures: a real server started as a subprocess on loopback, ephemeral ports."""

from __future__ import annotations

import filecmp
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest


@dataclass
class LiveServer:
    process: subprocess.Popen[bytes]
    http_port: int
    grpc_port: int
    log_path: Path

    @property
    def http_url(self) -> str:
        return f"http://127.0.0.1:{self.http_port}"

    @property
    def grpc_target(self) -> str:
        return f"127.0.0.1:{self.grpc_port}"

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 30.0) -> int:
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
    http_port: int = 0,
    wait: bool = True,
    timeout: float = 90.0,
) -> LiveServer:
    """Start ``cobra-ppm serve`` on 127.0.0.1; wait for its ready file unless told not to."""
    folder = Path(tempfile.mkdtemp(prefix="cobra-test-"))
    ready = folder / "ready.json"
    log_path = folder / "server.log"
    full_env = {**os.environ, "COBRA_LOG_LEVEL": "info", **(env or {})}
    command = [
        sys.executable,
        "-m",
        "cobra_ppm",
        "serve",
        "--host",
        "127.0.0.1",
        "--http-port",
        str(http_port),
        "--grpc-port",
        "0",
        "--workers",
        str(workers),
        "--ready-file",
        str(ready),
    ]
    log_file = log_path.open("wb")
    process = subprocess.Popen(command, stdout=log_file, stderr=subprocess.STDOUT, env=full_env)
    server = LiveServer(process, http_port, 0, log_path)
    if not wait:
        return server
    deadline = time.monotonic() + timeout
    while not ready.exists():
        if process.poll() is not None:
            raise RuntimeError(f"server exited early:\n{log_path.read_text()}")
        if time.monotonic() > deadline:
            process.kill()
            raise RuntimeError(f"server not ready in {timeout} s:\n{log_path.read_text()}")
        time.sleep(0.05)
    ports = json.loads(ready.read_text())
    server.http_port, server.grpc_port = ports["http_port"], ports["grpc_port"]
    return server


@pytest.fixture(scope="session")
def live_server() -> Iterator[LiveServer]:
    """A server with 2 workers shared by the test session."""
    server = start_server(workers=2)
    yield server
    server.stop()


# Under CI=true a skipped test is a failure: CI installs every package the suite drives
# (scripts/system_deps.sh and the dev extra), so a skip there means a missing install step.
@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()  # type: ignore[attr-defined]
    if os.environ.get("CI") == "true" and report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.longrepr = f"skipped under CI=true (a missing install step?): {reason}"


# The server distribution installs the client distribution from ./client as a copy
# (pip installs a path dependency non-editable); a copy older than ./client would make
# the tests, and the servers they start, run yesterday's client. Refuse to run then.
def _stale_client_files() -> list[str]:
    import cobra_ppm_client

    installed = Path(cobra_ppm_client.__file__).resolve().parent
    source = Path(__file__).resolve().parents[1] / "client" / "cobra_ppm_client"
    if installed == source.resolve() or not source.is_dir():
        return []
    names = sorted(
        str(p.relative_to(source)) for p in source.rglob("*.py*") if "__pycache__" not in p.parts
    )
    _, mismatch, missing = filecmp.cmpfiles(source, installed, names, shallow=False)
    return mismatch + missing


def pytest_sessionstart(session: pytest.Session) -> None:
    stale = _stale_client_files()
    if stale:
        pytest.exit(
            "the installed cobra_ppm_client differs from ./client "
            f"({', '.join(stale[:5])}): run .venv/bin/pip install -e ./client "
            "(editable, once) or the README's install command again",
            returncode=4,
        )
