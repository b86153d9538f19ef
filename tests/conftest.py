"""Shared fixtures: a real server started as a subprocess on loopback, ephemeral ports.

The launcher is the package's (``cobra_ppm.server.launcher``), shared with the benches.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from cobra_ppm.server.launcher import LiveServer, start_server

__all__ = ["LiveServer", "start_server"]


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
