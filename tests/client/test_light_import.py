"""The client installs and imports without the server's heavy stack."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = (
    "torch",
    "pyro",
    "pybullet",
    "numpy",
    "fastapi",
    "uvicorn",
    "starlette",
    "pydantic",
    "cobra_ppm.core",
    "cobra_ppm.server",
)

_PROBE = """
import json, sys
{body}
heavy = sorted(m for m in sys.modules if m.split(".")[0] in {top} or m in {full})
print(json.dumps(heavy))
"""


def loaded_heavy_modules(body: str) -> list[str]:
    tops = {m for m in HEAVY if "." not in m}
    full = {m for m in HEAVY if "." in m}
    code = _PROBE.format(body=body, top=sorted(tops), full=sorted(full))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    return list(json.loads(out.stdout.strip().splitlines()[-1]))


def test_importing_the_client_loads_no_heavy_module() -> None:
    body = (
        "import cobra_ppm_client\n"
        "from cobra_ppm_client import HttpClient, AsyncHttpClient, GrpcClient, AsyncGrpcClient\n"
        "HttpClient('http://127.0.0.1:1').close(); GrpcClient('127.0.0.1:1').close()"
    )
    assert loaded_heavy_modules(body) == []


def test_stability_help_loads_no_heavy_module() -> None:
    body = (
        "from cobra_ppm.cli import main\n"
        "try:\n"
        "    main(['stability', '--help'])\n"
        "except SystemExit as exit:\n"
        "    assert exit.code == 0, exit.code\n"
    )
    assert loaded_heavy_modules(body) == []


def test_next_best_action_help_lists_the_transport_options() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "cobra_ppm", "next-best-action", "--help"],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    assert "--grpc" in out.stdout
    assert "--url" in out.stdout
    assert "--grid" in out.stdout
