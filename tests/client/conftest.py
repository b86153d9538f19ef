"""Fixtures for the client tests: a real local server, started once per session.

``server`` is the session fixture ``live_server`` of ``tests/conftest.py`` when that
exists; otherwise this module starts one itself with the same launcher
(``cobra_ppm.server.launcher``: port 0 for both transports, one worker).
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cobra_ppm.server import launcher
from cobra_ppm.server.launcher import LiveServer

STARTUP_TIMEOUT_SECONDS = 180.0
LocalServer = LiveServer  # the name tests/deploy imports


def start_server(
    tmp_dir: Path,
    *,
    extra_args: tuple[str, ...] = (),
    env: dict[str, str] | None = None,
    command: list[str] | None = None,
) -> LiveServer:
    """One worker, free ports, the log in ``tmp_dir``: the shared launcher's call."""
    return launcher.start_server(
        1,
        env,
        args=extra_args,
        command=command,
        folder=tmp_dir,
        timeout=STARTUP_TIMEOUT_SECONDS,
    )


def stop_server(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=40)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.fixture(scope="session")
def _own_live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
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
