"""Fuzz a live server at scale: schemathesis on REST, hypothesis on gRPC (raw bytes too).

    python benchmarks/fuzz.py [--rest-cases 2500] [--grpc-cases 5000] [--workers 1]

Starts its own server on 127.0.0.1 (ephemeral ports) with tiny limits so each case
is cheap, runs the same generators as ``tests/reliability/test_fuzz.py``, and prints
cases, rate, status counts, failures (any 5xx / INTERNAL / UNKNOWN, malformed error
bodies, out-of-range answers), readiness afterwards and the server's own counters.
Exits 1 on any failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import httpx
from tests.conftest import start_server
from tests.reliability.conftest import TINY, metric
from tests.reliability.fuzzing import fuzz_grpc, fuzz_rest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rest-cases", type=int, default=2500)
    parser.add_argument("--grpc-cases", type=int, default=5000)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)

    server = start_server(workers=args.workers, env=TINY)
    try:
        reports = []
        if args.rest_cases:
            reports.append(fuzz_rest(server.http_url, args.rest_cases))
            print(reports[-1].summary(), flush=True)
        if args.grpc_cases:
            reports.append(fuzz_grpc(server.grpc_target, args.grpc_cases))
            print(reports[-1].summary(), flush=True)
        ready = httpx.get(f"{server.http_url}/readyz", timeout=10).status_code
        internal = metric(server, "cobra_requests_total", status="internal")
        restarts = metric(server, "cobra_worker_restarts_total")
        answered = metric(server, "cobra_requests_total")
    finally:
        code = server.stop()
    failures = [f for r in reports for f in r.failures]
    total = sum(r.cases for r in reports)
    print(
        f"total: {total} cases, {len(failures)} failures; /readyz after: {ready}; "
        f"server counted {answered:.0f} queries, {internal:.0f} internal, "
        f"{restarts:.0f} worker restarts; exit code {code}"
    )
    for failure in failures[:20]:
        print("FAIL", failure)
    return 1 if failures or ready != 200 or internal or code != 0 else 0


if __name__ == "__main__":
    raise SystemExit(main())
