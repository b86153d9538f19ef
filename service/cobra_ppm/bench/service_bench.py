"""Benchmarks through a real server: REST and gRPC latency, throughput, RSS, start time.

The server is started as a subprocess on 127.0.0.1 with free ports; every request
loop is bounded in count and time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import grpc
import httpx

from cobra_ppm.bench.workload import percentile
from cobra_ppm.core.types import Tower
from cobra_ppm.server import launcher
from cobra_ppm.server.grpc_service import SERVICE_NAME
from cobra_ppm.server.launcher import LiveServer as Server
from cobra_ppm.v1 import cobra_ppm_pb2 as pb

# the bench's servers: no cache (every request computes), quiet logs, a high request
# cap so the figures measure the pool and admission by cost, not the request count
BENCH_ENV = {"COBRA_CACHE_SIZE": "0", "COBRA_LOG_LEVEL": "warning", "COBRA_MAX_INFLIGHT": "256"}


@contextmanager
def running_server(
    workers: int, mode: str = "fast", cache: int = 0, extra_env: dict[str, str] | None = None
) -> Iterator[Server]:
    """The shared launcher's server with the bench's settings."""
    env = {**BENCH_ENV, "COBRA_CACHE_SIZE": str(cache), **(extra_env or {})}
    with launcher.running_server(workers, env, args=("--mode", mode)) as server:
        yield server


def stability_body(tower: Tower, seed: int, samples: int = 50) -> dict[str, Any]:
    return {"tower": tower.to_dict(), "samples": samples, "seed": seed}


def action_body(tower: Tower, seed: int, samples: int = 50) -> dict[str, Any]:
    return {"tower": tower.to_dict(), "samples": samples, "seed": seed, "grid": [5, 5]}


def _pb_tower(tower: Tower) -> pb.Tower:
    return pb.Tower(blocks=[pb.Block(position=list(b.position)) for b in tower.blocks])


def latency_rest(server: Server, path: str, bodies: list[dict[str, Any]]) -> list[float]:
    times = []
    with httpx.Client(base_url=server.http_url, timeout=300) as client:
        for body in bodies:
            started = time.perf_counter()
            client.post(path, json=body).raise_for_status()
            times.append((time.perf_counter() - started) * 1e3)
    return times


def latency_grpc(server: Server, method: str, requests: list[Any]) -> list[float]:
    times = []
    with grpc.insecure_channel(server.grpc_target) as channel:
        call = channel.unary_unary(
            f"/{SERVICE_NAME}/{method}",
            request_serializer=lambda m: m.SerializeToString(),
            response_deserializer=lambda b: b,
        )
        for request in requests:
            started = time.perf_counter()
            call(request, timeout=300)
            times.append((time.perf_counter() - started) * 1e3)
    return times


def grpc_stability(tower: Tower, seed: int, samples: int = 50) -> pb.StabilityRequest:
    return pb.StabilityRequest(tower=_pb_tower(tower), samples=samples, seed=seed)


def grpc_action(tower: Tower, seed: int, samples: int = 50) -> pb.NextBestActionRequest:
    return pb.NextBestActionRequest(tower=_pb_tower(tower), samples=samples, seed=seed, grid=[5, 5])


def throughput(
    server: Server, towers: list[Tower], *, concurrency: int, requests: int, max_seconds: float
) -> dict[str, Any]:
    """Closed-loop stability load on REST: distinct seeds (no cache), bounded."""
    lock = threading.Lock()
    counter = iter(range(requests))
    latencies: list[float] = []
    errors: dict[str, int] = {}
    stop_at = time.monotonic() + max_seconds

    def user() -> None:
        with httpx.Client(base_url=server.http_url, timeout=60) as client:
            while time.monotonic() < stop_at:
                with lock:
                    index = next(counter, None)
                if index is None:
                    return
                body = stability_body(towers[index % len(towers)], seed=10_000 + index)
                started = time.perf_counter()
                try:
                    code = client.post("/v1/stability", json=body).status_code
                except httpx.HTTPError as exc:
                    code = type(exc).__name__  # type: ignore[assignment]
                elapsed = (time.perf_counter() - started) * 1e3
                with lock:
                    if code == 200:
                        latencies.append(elapsed)
                    else:
                        errors[str(code)] = errors.get(str(code), 0) + 1

    started = time.monotonic()
    threads = [threading.Thread(target=user) for _ in range(concurrency)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.monotonic() - started
    return {
        "concurrency": concurrency,
        "completed": len(latencies),
        "errors": errors,
        "wall_s": wall,
        "per_s": len(latencies) / wall,
        "p50_ms": percentile(latencies, 50),
        "p99_ms": percentile(latencies, 99),
    }


def worker_rss_mb(server_pid: int) -> dict[str, float]:
    """Peak RSS (VmHWM) of the server and each worker process, MB."""

    def hwm(pid: int) -> float:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    out = {"server": hwm(server_pid)}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == server_pid:
            pid = int(stat.parent.name)
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            if b"multiprocessing" in cmdline and b"resource_tracker" not in cmdline:
                out[f"worker_{pid}"] = hwm(pid)
    return out
