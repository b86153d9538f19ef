"""Fixtures of the browser tests: the system Chromium driven by Playwright, a live server.

No browser can be downloaded here, so Playwright launches Debian's ``chromium``
(``scripts/system_deps.sh`` installs it). Without it the tests skip, which CI
(``CI=true``) turns into a failure.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import UNCACHED_ENV, LiveServer, start_server

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

API_KEY = "ui-test-key-0123456789"
SERVER_ENV = UNCACHED_ENV


@contextlib.contextmanager
def chromium() -> Iterator[Any]:
    """The system Chromium under Playwright's sync API, closed on exit. Playwright keeps
    an event loop on this thread while it runs: asyncio.run() cannot run beside it."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    if not CHROMIUM.exists():
        pytest.skip(f"no system browser at {CHROMIUM} (apt-get install chromium)")
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    with chromium() as launched:
        yield launched


@pytest.fixture(scope="session")
def ui_server(uncached_server: LiveServer) -> LiveServer:
    """A one-worker server without the answer cache, so every query is computed.

    The deadline is longer than the default 30 s: the machine running the tests may be
    shared, and a next-best action that is slow is still the answer to compare. (The
    session's ``uncached_server``, which the ROS tests share.)
    """
    return uncached_server


@pytest.fixture(scope="session")
def keyed_server() -> Iterator[LiveServer]:
    """The same with API keys on; one for the session (test_served and test_page)."""
    server = start_server(workers=1, env={**SERVER_ENV, "COBRA_API_KEYS": API_KEY})
    yield server
    server.stop()
