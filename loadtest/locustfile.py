"""Locust load test for COBRA-PPM: an HTTP user and a gRPC user sending realistic towers.

Headless run against a local server (REST on 8000, gRPC on 50051)::

    cobra-ppm serve --workers 2 &
    locust -f loadtest/locustfile.py --headless -u 4 -r 2 -t 30s --host http://127.0.0.1:8000

Both user classes run by default (equal weight); pick one by naming it at the end:
``... --host http://127.0.0.1:8000 HttpRobot`` or ``... GrpcRobot``. The gRPC user
connects to ``$COBRA_GRPC`` (default 127.0.0.1:50051). Each user mixes the two
queries, 3 stability queries for 1 next-best-action, on random towers with random
seeds (see ``towers.py`` for the sizes and the ``COBRA_LOAD_*`` variables).

Nothing is retried here: a 429 or 503 counts as a failure, so that the run
shows how much the server turns away. Each request carries a deadline
(``COBRA_LOAD_TIMEOUT`` seconds, default 30) as ``x-timeout-ms`` / gRPC deadline.
"""

from __future__ import annotations

import os
import random
import time
from typing import Any

# gRPC's C core must cooperate with gevent, which locust runs its users on;
# this has to happen before any channel exists.
import grpc.experimental.gevent as grpc_gevent

grpc_gevent.init_gevent()

from locust import HttpUser, User, between, task  # noqa: E402
from towers import LoadShape, next_best_action_body, stability_body  # noqa: E402

from cobra_ppm_client import (  # noqa: E402
    CobraClientError,
    GrpcClient,
    NextBestActionRequest,
    RetryPolicy,
    StabilityRequest,
)

SHAPE = LoadShape.from_env()
TIMEOUT = float(os.environ.get("COBRA_LOAD_TIMEOUT", "30"))


class HttpRobot(HttpUser):
    """A robot querying over REST (locust's HTTP client, so its stats are locust's own)."""

    wait_time = between(0.05, 0.3)

    def on_start(self) -> None:
        self.rng = random.Random()
        self.headers = {"x-timeout-ms": str(int(TIMEOUT * 1000))}
        api_key = os.environ.get("COBRA_API_KEY")
        if api_key:
            self.headers["authorization"] = f"Bearer {api_key}"

    def _post(self, path: str, name: str, body: dict[str, Any], required: str) -> None:
        with self.client.post(
            path, json=body, headers=self.headers, name=name, timeout=TIMEOUT + 1,
            catch_response=True,
        ) as response:  # fmt: skip
            if response.status_code != 200:
                response.failure(f"HTTP {response.status_code}: {response.text[:200]}")
                return
            answer = response.json()
            if required not in answer or answer.get("seed") != body["seed"]:
                response.failure(f"answer breaks the contract: {sorted(answer)}")

    @task(3)
    def stability(self) -> None:
        self._post("/v1/stability", "stability", stability_body(self.rng, SHAPE), "p_stable")

    @task(1)
    def next_best_action(self) -> None:
        body = next_best_action_body(self.rng, SHAPE)
        self._post("/v1/next-best-action", "next-best-action", body, "action")


class GrpcRobot(User):
    """A robot querying over gRPC with the client library; each call is reported to locust."""

    wait_time = between(0.05, 0.3)
    host = os.environ.get("COBRA_GRPC", "127.0.0.1:50051")

    def on_start(self) -> None:
        self.rng = random.Random()
        self.grpc = GrpcClient(
            os.environ.get("COBRA_GRPC", "127.0.0.1:50051"),
            api_key=os.environ.get("COBRA_API_KEY") or None,
            timeout=TIMEOUT,
            retry=RetryPolicy.none(),
        )

    def on_stop(self) -> None:
        self.grpc.close()

    def _call(self, name: str, request: StabilityRequest | NextBestActionRequest) -> None:
        started = time.perf_counter()
        error: Exception | None = None
        try:
            answer = self.grpc.send(request)
            if answer.seed != request.seed:
                error = AssertionError(f"seed {answer.seed} != {request.seed}")
        except CobraClientError as exc:
            error = exc
        self.environment.events.request.fire(
            request_type="grpc",
            name=name,
            response_time=(time.perf_counter() - started) * 1000.0,
            response_length=0,
            exception=error,
            context={},
        )

    @task(3)
    def stability(self) -> None:
        body = stability_body(self.rng, SHAPE)
        self._call("stability", StabilityRequest.from_dict(body))

    @task(1)
    def next_best_action(self) -> None:
        body = next_best_action_body(self.rng, SHAPE)
        self._call("next-best-action", NextBestActionRequest.from_dict(body))
