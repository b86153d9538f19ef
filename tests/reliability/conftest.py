"""Fixtures of the reliability tests: small, cheap servers and metric/info helpers."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from tests.conftest import LiveServer, start_server

# Every query costs a few milliseconds: at most 4 samples, a 0.2 s physics horizon,
# grids up to 3 x 3, towers up to 3 blocks. Fuzzing and limit tests stay cheap.
TINY: dict[str, str] = {
    "COBRA_MAX_SAMPLES": "4",
    "COBRA_DEFAULT_SAMPLES": "2",
    "COBRA_HORIZON_S": "0.2",
    "COBRA_MAX_GRID": "3",
    "COBRA_GRID_LENGTH": "2",
    "COBRA_GRID_WIDTH": "2",
    "COBRA_MAX_BLOCKS": "3",
    "COBRA_LOG_LEVEL": "warning",
}

ONE_BLOCK: dict[str, Any] = {"blocks": [{"position": [0.0, 0.0, 0.0375]}]}
THREE_BLOCKS: dict[str, Any] = {
    "blocks": [
        {"position": [0.0, 0.0, 0.0375]},
        {"position": [0.02, 0.005, 0.1125]},
        {"position": [0.036, 0.0, 0.1875]},
    ]
}


@pytest.fixture(scope="session")
def tiny_server() -> Iterator[LiveServer]:
    """One worker, tiny limits (see ``TINY``); one for the session: the modules using it
    (limits, fuzz) only read its answers."""
    server = start_server(workers=1, env=TINY)
    yield server
    server.stop()


def metric(server: LiveServer, name: str, **labels: str) -> float:
    """The sum of a metric's samples whose labels include ``labels`` (0 when absent)."""
    text = httpx.get(f"{server.http_url}/metrics", timeout=10).text
    total = 0.0
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            if sample.name == name and all(sample.labels.get(k) == v for k, v in labels.items()):
                total += sample.value
    return total


def info(server: LiveServer, headers: dict[str, str] | None = None) -> dict[str, Any]:
    return dict(httpx.get(f"{server.http_url}/v1/info", headers=headers, timeout=10).json())
