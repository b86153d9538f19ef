"""The OpenAPI document matches the behaviour: a bounded schemathesis run is clean.

Schemathesis 4 with every check (status codes, content types, response schemas,
schema-valid requests accepted, schema-invalid ones refused) against a live
loopback server with tiny limits, so each generated query costs milliseconds.
Bounded: a few examples per operation, a time budget, a fixed seed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cobra_ppm.server.launcher import InProcessServer, in_process
from cobra_ppm.server.settings import Settings
from tests.reliability.conftest import TINY

CROSS_FIELD = re.compile(
    r"prior\[\d+\]\.block: must be a block index"
    r"|every look must show the same"
    r"|the mass of the block it rests on"
    r"|action: \(.*\) is off the top face"
    r"|outcome\.moved\[\d+\]: must be a block index from 0 to"
    r"|outcome\.moved: a tower that (stood|fell)"
    # the scene's geometry (SPEC §9): what rests on what, read from the poses
    r"|above the nearest surface beneath it"
    r"|below the table top"
    r"|interpenetrates (tower|observations\[\d+\])\.blocks"
    r"|no block has the id"
    r"|is the id of blocks"
    r"|every look shows the same blocks"
    r"|a block laid across two needs them level"
)
ST = shutil.which("st", path=str(Path(sys.executable).parent)) or "st"


@pytest.fixture(scope="module")
def server() -> Iterator[InProcessServer]:
    tiny = {k.removeprefix("COBRA_").lower(): v for k, v in TINY.items()}
    settings = Settings(http_port=0, grpc_port=0, workers=1, cache_size=0, **tiny)
    with in_process(settings) as live:
        yield live


def test_metrics_is_documented_as_prometheus_text(server: InProcessServer) -> None:
    document = httpx.get(f"{server.http_url}/openapi.json", timeout=10).json()
    content = document["paths"]["/metrics"]["get"]["responses"]["200"]["content"]
    assert list(content) == ["text/plain"]
    served = httpx.get(f"{server.http_url}/metrics", timeout=10)
    assert served.headers["content-type"].split(";")[0] == "text/plain"


def test_a_zero_quaternion_is_outside_the_schema(server: InProcessServer) -> None:
    document = httpx.get(f"{server.http_url}/openapi.json", timeout=10).json()
    orientation = document["components"]["schemas"]["BlockModel"]["properties"]["orientation"]
    array = next(b for b in orientation["anyOf"] if b.get("type") == "array")
    assert array["contains"] == {"anyOf": [{"minimum": 1e-6}, {"maximum": -1e-6}]}
    body = {
        "tower": {"blocks": [{"position": [0, 0, 0.0375], "orientation": [0, 0, 0, 1e-7]}]},
        "samples": 2.0,  # an integral number is an integer, as JSON Schema says
    }
    refused = httpx.post(f"{server.http_url}/v1/stability", json=body, timeout=30)
    assert refused.status_code == 422
    assert refused.json()["error"]["field"] == "tower.blocks[0].orientation"
    body["tower"]["blocks"][0]["orientation"] = [0, 0, 0, 1e-6]
    assert httpx.post(f"{server.http_url}/v1/stability", json=body, timeout=30).status_code == 200


def test_schemathesis_with_every_check_finds_no_mismatch(server: InProcessServer) -> None:
    command = [
        ST,
        "run",
        f"{server.http_url}/openapi.json",
        "--checks",
        "all",
        "--max-examples",
        "5",
        "--max-time",
        "20",
        "--seed",
        "1",
        "--workers",
        "1",
        "--no-shrink",
        "--request-timeout",
        "30",
    ]
    run = subprocess.run(command, capture_output=True, text=True, timeout=300)
    print(run.stdout)
    assert "Tested: 7" in run.stdout
    if run.returncode != 0:
        # the rules JSON Schema cannot say, across fields (documented in docs/reliability.md):
        # a prior's block index below the tower's block count, every look of the same
        # blocks, and touching blocks at most max_mass_ratio apart in mass; a counterfactual's
        # action on the target's face, its moved indices in range and agreeing with stood;
        # the scene's geometry (no block floating, sunken or inside another; ids that exist)
        cases = re.split(r"\n\s*\d+\. Test Case ID: ", run.stdout)[1:]
        unexplained = [case for case in cases if not ("ST202" in case and CROSS_FIELD.search(case))]
        assert cases and not unexplained, run.stdout[-6000:] + run.stderr[-2000:]
