"""Shared fixtures: a real server started as a subprocess on loopback, ephemeral ports.

The launcher is the package's (``cobra_ppm.server.launcher``), shared with the benches.
"""

from __future__ import annotations

import filecmp
import gc
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cobra_ppm.server.launcher import LiveServer, start_server

__all__ = ["UNCACHED_ENV", "LiveServer", "start_server"]

UNCACHED_ENV = {"COBRA_CACHE_SIZE": "0", "COBRA_DEFAULT_TIMEOUT_S": "120"}


@pytest.fixture(scope="session")
def live_server() -> Iterator[LiveServer]:
    """A server with 2 workers shared by the test session."""
    server = start_server(workers=2)
    yield server
    server.stop()


@pytest.fixture(scope="session")
def uncached_server() -> Iterator[LiveServer]:
    """One worker, answer cache off (every query computed), a 120 s default deadline.

    Shared by the page's and the ROS bridge's tests, which compare what their surface
    shows with the same query over REST: computed twice, never served from the cache.
    """
    server = start_server(
        workers=1, env={"COBRA_CACHE_SIZE": "0", "COBRA_DEFAULT_TIMEOUT_S": "120"}
    )
    yield server
    server.stop()


@pytest.fixture(scope="session")
def ros_world(uncached_server: LiveServer) -> Iterator[Any]:
    """A ROS master with the bridge ``/bridge`` (REST, the documented client install) on
    ``uncached_server``, one for the session: the bridge's tests start their other
    bridges in it, the surface-parity test queries ``/bridge``. Skips without ROS."""
    from tests.ros.harness import RosWorld, missing_ros

    reason = missing_ros()
    if reason is not None:
        pytest.skip(reason)
    world = RosWorld.start()
    try:
        world.start_bridge("bridge", url=uncached_server.http_url, timeout=20.0)
        yield world
    finally:
        world.stop()


# Collection imports torch, Pyro, PyBullet, FastAPI...: without the cyclic collector, then
# frozen, as the server and its workers start (cobra_ppm/server/startup.py)
def pytest_configure(config: pytest.Config) -> None:
    gc.disable()


def pytest_collection_finish(session: pytest.Session) -> None:
    gc.freeze()
    gc.enable()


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
