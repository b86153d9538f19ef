"""The load-test tools: the tower generator, a bounded locust smoke run and the bench,
both against a real local server, with zero failed requests."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import random
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

LOADTEST = Path(__file__).resolve().parents[2] / "loadtest"
SMOKE_ENV = {
    "COBRA_LOAD_SAMPLES": "8",
    "COBRA_LOAD_NBA_SAMPLES": "4",
    "COBRA_LOAD_GRID": "2x2",
    "COBRA_LOAD_MAX_BLOCKS": "3",
}


def load_script(name: str) -> ModuleType:
    """Import ``loadtest/NAME.py`` the way the scripts see each other (their folder on the path)."""
    if name in sys.modules:
        return sys.modules[name]
    sys.path.insert(0, str(LOADTEST))
    try:
        spec = importlib.util.spec_from_file_location(name, LOADTEST / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while being built
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(LOADTEST))
    return module


def test_generated_towers_are_valid_requests_for_the_core() -> None:
    from cobra_ppm.core.types import Tower

    towers = load_script("towers")
    shape = towers.LoadShape.from_env(SMOKE_ENV)
    assert shape.grid == (2, 2) and shape.stability_samples == 8
    rng = random.Random(3)
    for _ in range(50):
        body = towers.stability_body(rng, shape)
        tower = Tower.from_dict(body["tower"])
        assert 2 <= len(tower) <= 3
        heights = [b.position[2] for b in tower.blocks]
        assert heights == pytest.approx([0.0375 + 0.075 * i for i in range(len(tower))])
        assert 0 <= body["seed"] < 2**63
        nba = towers.next_best_action_body(rng, shape)
        assert 1 <= len(Tower.from_dict(nba["tower"])) <= 2
        assert nba["grid"] == [2, 2]


def _stats(prefix: Path) -> list[dict[str, str]]:
    with open(f"{prefix}_stats.csv", newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.mark.slow
def test_locust_smoke_run_has_zero_failures(server: Any, tmp_path: Path) -> None:
    prefix = tmp_path / "smoke"
    env = {**os.environ, **SMOKE_ENV, "COBRA_GRPC": server.grpc_target}
    out = subprocess.run(
        [
            sys.executable, "-m", "locust", "-f", str(LOADTEST / "locustfile.py"),
            "--headless", "-u", "2", "-r", "2", "-t", "8s", "--stop-timeout", "10",
            "--host", server.http_url, "--csv", str(prefix), "--only-summary",
        ],
        capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path,
    )  # fmt: skip
    rows = {(r["Type"], r["Name"]): r for r in _stats(prefix)}
    assert out.returncode == 0, out.stderr[-3000:]
    total = rows[("", "Aggregated")]
    assert int(total["Failure Count"]) == 0
    assert int(total["Request Count"]) >= 4
    # both users ran: REST requests and gRPC requests were both made
    assert {kind for kind, name in rows if name != "Aggregated"} == {"POST", "grpc"}


@pytest.mark.slow
def test_bench_reports_percentiles_for_both_transports(server: Any, tmp_path: Path) -> None:
    report = tmp_path / "bench.json"
    out = subprocess.run(
        [
            sys.executable, str(LOADTEST / "bench_load.py"),
            "--http", server.http_url, "--grpc", server.grpc_target,
            "--concurrency", "2", "--requests", "6", "--duration", "15",
            "--samples", "8", "--nba-samples", "4", "--grid", "2x2", "--max-blocks", "3",
            "--json", str(report),
        ],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    phases = json.loads(report.read_text())["phases"]
    assert [(p["transport"], p["query"]) for p in phases] == [
        ("rest", "stability"),
        ("rest", "next-best-action"),
        ("grpc", "stability"),
        ("grpc", "next-best-action"),
    ]
    for phase in phases:
        assert phase["errors"] == 0
        assert phase["ok"] == 6
        assert 0 < phase["p50_ms"] <= phase["p95_ms"] <= phase["p99_ms"]
        assert phase["throughput_rps"] > 0
    assert "p99 ms" in out.stdout.splitlines()[0]


def test_percentile_is_nearest_rank() -> None:
    bench = load_script("bench_load")
    values = [float(v) for v in range(1, 101)]
    assert bench.percentile(values, 50) == 50.0
    assert bench.percentile(values, 95) == 95.0
    assert bench.percentile(values, 99) == 99.0
    assert bench.percentile([7.0], 99) == 7.0
