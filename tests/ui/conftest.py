"""Fixtures of the browser tests: live servers for the page (the session's ``browser``,
the system Chromium under Playwright, is in ``tests/conftest.py``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.conftest import UNCACHED_ENV, LiveServer, start_server

API_KEY = "ui-test-key-0123456789"
SERVER_ENV = UNCACHED_ENV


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
