"""A bounded closed-loop load over REST and gRPC, for the overload, shutdown and soak runs.

Each client thread sends the same seeded query again and again (cache off on the
server, so every one is computed) until its count or the time budget runs out,
and records what it got: the answer's numbers, an error code, or a transport error.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import grpc
import httpx

from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1 import cobra_ppm_pb2_grpc as pb_grpc
from cobra_ppm_client.v1.convert import to_dict, to_message


@dataclass
class Outcome:
    transport: str
    status: str  # "200", "429", "503", ... or a gRPC code name, or "transport-error"
    seconds: float
    answer: dict[str, Any] | None = None
    code: str | None = None  # the contract's error code
    retry_after: str | None = None


@dataclass
class LoadResult:
    outcomes: list[Outcome] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, outcome: Outcome) -> None:
        with self.lock:
            self.outcomes.append(outcome)

    def statuses(self) -> Counter[str]:
        return Counter(f"{o.transport}:{o.status}" for o in self.outcomes)

    def accepted(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.answer is not None]


def stability_message(body: dict[str, Any]) -> pb.StabilityRequest:
    return to_message(body, pb.StabilityRequest)


def answer_numbers(answer: dict[str, Any]) -> dict[str, Any]:
    keys = ("p_stable", "stable", "threshold", "samples", "ess", "interval", "seed")
    return {k: answer[k] for k in keys}


def _grpc_numbers(reply: pb.StabilityResponse) -> dict[str, Any]:
    return answer_numbers(to_dict(reply))


def rest_client(
    url: str,
    body: dict[str, Any],
    result: LoadResult,
    *,
    count: int,
    until: float,
    stop_on_refusal: bool = False,
    pause_s: float = 0.0,
) -> None:
    with httpx.Client(timeout=60) as client:
        for _ in range(count):
            if time.monotonic() > until:
                return
            started = time.perf_counter()
            try:
                response = client.post(f"{url}/v1/stability", json=body)
            except httpx.TransportError as exc:
                result.add(Outcome("rest", f"transport-error:{type(exc).__name__}", 0.0))
                if stop_on_refusal:
                    return
                time.sleep(0.05)
                continue
            seconds = time.perf_counter() - started
            if response.status_code == 200:
                outcome = Outcome("rest", "200", seconds, answer_numbers(response.json()))
            else:
                error = response.json().get("error", {})
                outcome = Outcome(
                    "rest",
                    str(response.status_code),
                    seconds,
                    code=error.get("code"),
                    retry_after=response.headers.get("retry-after"),
                )
            result.add(outcome)
            if stop_on_refusal and response.status_code == 503:
                return
            if pause_s:
                time.sleep(pause_s)


def grpc_client(
    target: str,
    body: dict[str, Any],
    result: LoadResult,
    *,
    count: int,
    until: float,
    stop_on_refusal: bool = False,
    pause_s: float = 0.0,
) -> None:
    message = stability_message(body)
    with grpc.insecure_channel(target) as channel:
        stub = pb_grpc.CobraPPMStub(channel)
        for _ in range(count):
            if time.monotonic() > until:
                return
            started = time.perf_counter()
            try:
                reply = stub.PredictStability(message, timeout=60)
            except grpc.RpcError as exc:
                trailing = dict(exc.trailing_metadata() or ())
                result.add(
                    Outcome(
                        "grpc",
                        exc.code().name,
                        time.perf_counter() - started,
                        code=trailing.get("cobra-code"),
                        retry_after=trailing.get("retry-after"),
                    )
                )
                if stop_on_refusal and exc.code() == grpc.StatusCode.UNAVAILABLE:
                    return
                continue
            result.add(Outcome("grpc", "OK", time.perf_counter() - started, _grpc_numbers(reply)))
            if pause_s:
                time.sleep(pause_s)


def run_load(
    url: str,
    target: str,
    body: dict[str, Any],
    *,
    rest_clients: int,
    grpc_clients: int,
    count: int,
    seconds: float,
    stop_on_refusal: bool = False,
    pause_s: float = 0.0,
) -> tuple[LoadResult, list[threading.Thread]]:
    """Start the client threads; the caller joins them (see ``join``)."""
    result = LoadResult()
    until = time.monotonic() + seconds
    kwargs = {
        "count": count,
        "until": until,
        "stop_on_refusal": stop_on_refusal,
        "pause_s": pause_s,
    }
    threads = [
        threading.Thread(target=rest_client, args=(url, body, result), kwargs=kwargs)
        for _ in range(rest_clients)
    ] + [
        threading.Thread(target=grpc_client, args=(target, body, result), kwargs=kwargs)
        for _ in range(grpc_clients)
    ]
    for thread in threads:
        thread.start()
    return result, threads


def join(threads: list[threading.Thread], timeout: float) -> None:
    deadline = time.monotonic() + timeout
    for thread in threads:
        thread.join(max(0.0, deadline - time.monotonic()))
    assert not any(t.is_alive() for t in threads), "a load client hung"


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]
