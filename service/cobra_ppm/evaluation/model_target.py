"""Where an evaluation's model queries go: this process, or a deployed service.

A campaign's cases are drawn, perceived and executed in MuJoCo locally (the world
of SPEC §4 lives here); only the model's queries (the REST bodies of SPEC §6)
travel. In process, :func:`local_answer` runs them on this process's Reasoner;
with ``--url`` or ``--grpc`` a :class:`ServiceModel` sends them to a deployed
service, ``concurrency`` at a time, so a campaign scales with the deployment's
replicas. Both give the same numbers for the same seeds: a query's answer
depends only on its body (the service's fast path is the in-process one).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Literal

from tqdm import tqdm

from cobra_ppm.evaluation.runner import run_records

Method = Literal["stability", "next_best_action", "counterfactual"]
Record = dict[str, Any]


def local_answer(method: Method, body: dict[str, Any]) -> dict[str, Any]:
    """The answer of this process's Reasoner (fast mode) to one wire body."""
    from cobra_ppm.core.queries import action_query, counterfactual_query, stability_query
    from cobra_ppm.evaluation.runner import reasoner

    engine = reasoner()
    if method == "stability":
        return dict(engine.run_stability(stability_query(body, engine.defaults)).to_dict())
    if method == "counterfactual":
        query = counterfactual_query(body, engine.defaults)
        return dict(engine.run_counterfactual(query).to_dict())
    return dict(engine.run_next_best_action(action_query(body, engine.defaults)).to_dict())


@dataclass(frozen=True)
class ServiceTarget:
    """A deployed service: ``url`` (REST) or ``grpc`` (host:port), and an optional key."""

    url: str | None = None
    grpc: str | None = None
    api_key: str | None = None
    concurrency: int = 4
    timeout_s: float = 300.0

    def __post_init__(self) -> None:
        if (self.url is None) == (self.grpc is None):
            raise ValueError("give exactly one of url and grpc")
        if self.concurrency < 1:
            raise ValueError("concurrency must be at least 1")

    @property
    def name(self) -> str:
        return self.url if self.url is not None else f"grpc://{self.grpc}"


class ServiceModel:
    """Sends wire bodies to a deployed service with the Python client; safe across threads."""

    def __init__(self, target: ServiceTarget) -> None:
        from cobra_ppm_client import GrpcClient, HttpClient

        self.target = target
        self._client: Any
        if target.url is not None:
            self._client = HttpClient(target.url, api_key=target.api_key, timeout=target.timeout_s)
        else:
            self._client = GrpcClient(
                target.grpc or "", api_key=target.api_key, timeout=target.timeout_s
            )

    def answer(self, method: Method, body: dict[str, Any]) -> dict[str, Any]:
        from cobra_ppm_client import (
            CounterfactualRequest,
            NextBestActionRequest,
            StabilityRequest,
        )

        kinds: dict[str, Any] = {
            "stability": StabilityRequest,
            "next_best_action": NextBestActionRequest,
            "counterfactual": CounterfactualRequest,
        }
        request: Any = kinds[method].from_dict(body)
        return dict(self._client.send(request).to_dict())

    def answer_all(
        self,
        method: Method,
        bodies: Sequence[dict[str, Any]],
        *,
        progress: bool = True,
        description: str = "queries",
    ) -> list[dict[str, Any]]:
        """Every body's answer, in order, ``concurrency`` requests in flight."""
        bar = tqdm(total=len(bodies), desc=description, disable=not progress, unit="query")
        try:
            with ThreadPoolExecutor(self.target.concurrency) as threads:
                answers = []
                for answer in threads.map(lambda b: self.answer(method, b), bodies):
                    answers.append(answer)
                    bar.update()
                return answers
        finally:
            bar.close()

    def close(self) -> None:
        self._client.close()

    def __enter__(self) -> ServiceModel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def campaign_records(
    jobs: list[Any],
    *,
    method: Method,
    local_case: Callable[[Any], Record],
    perceive_case: Callable[[Any], Record],
    finish: Callable[[list[Record], list[Record]], list[Record]],
    service: ServiceTarget | None,
    workers: int,
    description: str,
    progress: bool = True,
) -> list[Record]:
    """Every case's record, the model's queries answered here or by ``service``.

    In process, ``local_case`` does a whole case (perceive, ask this process's
    Reasoner, score) in the pool. With a service, the cases are perceived in the pool
    (``perceive_case``: a record with the query's ``body``), every body is sent to the
    service, and ``finish(perceived, answers)`` scores them (it may use the pool again).
    """
    if service is None:
        return run_records(
            local_case, jobs, workers=workers, description=description, progress=progress
        )
    perceived = run_records(
        perceive_case, jobs, workers=workers, description="perceive", progress=progress
    )
    with ServiceModel(service) as model:
        answers = model.answer_all(method, [r["body"] for r in perceived], progress=progress)
    return finish(perceived, answers)
