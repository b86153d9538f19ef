"""The transport-neutral service: what a request goes through, whoever carries it.

REST and gRPC handlers map their wire message to a plain dict, call
:meth:`InferenceService.stability` or :meth:`InferenceService.next_best_action`,
and map the answer (a dict of SPEC §6) or the :class:`CobraError` back. Here live
admission control, deadlines, the answer cache, splitting a next-best-action
query over the pool, metrics and the one log line per request.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Iterator, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from cobra_ppm import __version__
from cobra_ppm.core.adaptive import Allocation, Outcomes, adaptive_plan
from cobra_ppm.core.envelope import DEFAULT_ENVELOPE
from cobra_ppm.core.physics import Routes
from cobra_ppm.core.queries import ActionQuery, StabilityQuery, action_query, stability_query
from cobra_ppm.core.reasoner import (
    CandidatePart,
    action_points,
    adaptive_points,
    assemble,
    assemble_adaptive,
    centroid_queries,
    choose,
    covers,
    distinct,
    merge_outcomes,
    merge_parts,
    pooled_mean,
)
from cobra_ppm.errors import (
    CobraError,
    DeadlineExceeded,
    NotReady,
    Overloaded,
    WorkerCrashed,
)
from cobra_ppm.server.deal import fixed_deal
from cobra_ppm.server.metrics import Metrics
from cobra_ppm.server.pool import JobOutcome, WorkerPool
from cobra_ppm.server.settings import Settings

log = logging.getLogger("cobra_ppm.request")


@dataclass
class CallContext:
    """Per-request facts the transports pass in."""

    transport: str  # "rest" | "grpc"
    request_id: str
    timeout_s: float | None = None  # the client's deadline, if it sent one


class _Cache:
    """A small LRU of answers to identical requests (explicit seed only)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[str, dict[str, Any]] = OrderedDict()

    def get(self, key: str) -> dict[str, Any] | None:
        if self.size == 0 or key not in self._items:
            return None
        self._items.move_to_end(key)
        return self._items[key]

    def put(self, key: str, value: dict[str, Any]) -> None:
        if self.size == 0:
            return
        self._items[key] = value
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)


def _cache_key(kind: str, query: StabilityQuery | ActionQuery) -> str:
    return kind + json.dumps(asdict(query), sort_keys=True, default=str)


def _check_finite(answer: Mapping[str, Any]) -> None:
    """A NaN would leave as JSON null in a 200: make it the bug (500 / INTERNAL) it is."""
    numbers = [answer.get("p_stable"), answer.get("ess")]
    numbers += [c.get("p_stable") for c in answer.get("candidates", ())]
    if any(isinstance(x, float) and not np.isfinite(x) for x in numbers):
        raise ArithmeticError("the computation gave a non-finite probability")


class InferenceService:
    def __init__(self, settings: Settings, pool: WorkerPool, metrics: Metrics) -> None:
        self.settings = settings
        self.pool = pool
        self.metrics = metrics
        self.defaults = settings.defaults()
        self.draining = False
        self.inflight = 0
        self.reference_inflight = 0
        self._idle = asyncio.Event()
        self._idle.set()
        self._cache = _Cache(settings.cache_size)
        self.started_at = time.monotonic()

    # -- state ---------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        return self.pool.ready and not self.draining

    def info(self) -> dict[str, Any]:
        import pybullet
        import pyro
        import torch

        return {
            "service": "cobra-ppm",
            "version": __version__,
            "versions": {
                "cobra_ppm": __version__,
                "torch": torch.__version__,
                "pyro": pyro.__version__,
                "pybullet": str(pybullet.getAPIVersion()),
            },
            "defaults": self.defaults.as_dict(),
            "limits": {
                **self.defaults.limits.as_dict(),
                "min_sigma": self.settings.min_sigma,
                "max_body_bytes": self.settings.max_body_bytes,
                "max_timeout_s": self.settings.max_timeout_s,
            },
            "physics": asdict(self.settings.physics()),
            # where the fast path's shortcuts were measured to agree with the reference
            "envelope": DEFAULT_ENVELOPE.as_dict(),
            "pool": {
                "workers": self.pool.size,
                "alive": self.pool.alive,
                "busy": self.pool.busy,
                "restarts": self.pool.restarts,
                "retired_deal_slots": self.pool.counters.retired,
                "pids": self.pool.pids(),
            },
            "settings": self.settings.public(),
            "ready": self.ready,
        }

    async def drain(self, timeout: float) -> bool:
        """Refuse new requests and wait for the admitted ones; True if all finished."""
        self.draining = True
        try:
            await asyncio.wait_for(self._idle.wait(), timeout)
            return True
        except TimeoutError:
            return False

    # -- the two queries -------------------------------------------------------------

    async def stability(self, body: Mapping[str, Any], ctx: CallContext) -> dict[str, Any]:
        return await self._handle("stability", body, ctx, self._stability)

    async def next_best_action(self, body: Mapping[str, Any], ctx: CallContext) -> dict[str, Any]:
        return await self._handle("next_best_action", body, ctx, self._next_best_action)

    async def _handle(
        self,
        method: str,
        body: Mapping[str, Any],
        ctx: CallContext,
        compute: Callable[[Any, float], Awaitable[dict[str, Any]]],
    ) -> dict[str, Any]:
        started = time.perf_counter()
        status = "ok"
        answer: dict[str, Any] | None = None
        query: Any = None
        try:
            self._admit()
            try:
                query = (stability_query if method == "stability" else action_query)(
                    body, self.defaults
                )
                deadline = time.monotonic() + self._timeout(ctx)
                key = _cache_key(method, query) if body.get("seed") is not None else None
                cached = self._cache.get(key) if key else None
                if cached is not None:
                    self.metrics.cache_hits.labels(method).inc()
                    answer = dict(cached)
                else:
                    with self._reference_slot(query):
                        answer = await compute(query, deadline)
                    _check_finite(answer)
                    if key:
                        self._cache.put(key, answer)
                answer["elapsed_ms"] = (time.perf_counter() - started) * 1e3
                return answer
            finally:
                self._leave()
        except CobraError as exc:
            status = exc.code
            raise
        except asyncio.CancelledError:
            status = "cancelled"
            raise
        except Exception:
            status = "internal"
            log.exception("internal error", extra={"request_id": ctx.request_id})
            raise
        finally:
            elapsed = time.perf_counter() - started
            self.metrics.requests.labels(ctx.transport, method, status).inc()
            self.metrics.duration.labels(ctx.transport, method).observe(elapsed)
            log.info(
                "request",
                extra={
                    "transport": ctx.transport,
                    "method": method,
                    "status": status,
                    "latency_ms": round(elapsed * 1e3, 3),
                    "request_id": ctx.request_id,
                    "samples": getattr(query, "samples", None),
                    "seed": getattr(query, "seed", None),
                    "p_stable": None if answer is None else answer.get("p_stable"),
                },
            )

    def _admit(self) -> None:
        # pool.serving, not pool.ready: while one worker is being replaced the others
        # keep answering (readiness says false, so balancers can steer away meanwhile)
        if self.draining or not self.pool.serving:
            self.metrics.rejected.labels("not_ready").inc()
            raise NotReady(
                "the service is not ready" if not self.draining else "the service is draining"
            )
        if self.inflight >= self.settings.max_inflight:
            self.metrics.rejected.labels("overloaded").inc()
            raise Overloaded(
                f"{self.inflight} requests in flight (limit {self.settings.max_inflight})",
                retry_after=self.settings.retry_after_s,
            )
        self.inflight += 1
        self._idle.clear()
        self.metrics.inflight.set(self.inflight)

    @contextlib.contextmanager
    def _reference_slot(self, query: Any) -> Iterator[None]:
        """Admit a reference-mode query only while fewer than the limit run."""
        reference = query.mode == "reference"  # asked for by the request itself
        if reference and self.reference_inflight >= self.settings.max_reference_inflight:
            self.metrics.rejected.labels("overloaded").inc()
            raise Overloaded(
                f"{self.reference_inflight} reference-mode requests in flight (limit "
                f"{self.settings.max_reference_inflight}); the fast mode answers without limit",
                retry_after=self.settings.retry_after_s,
            )
        self.reference_inflight += reference
        try:
            yield
        finally:
            self.reference_inflight -= reference

    def _leave(self) -> None:
        self.inflight -= 1
        self.metrics.inflight.set(self.inflight)
        if self.inflight == 0:
            self._idle.set()

    def _timeout(self, ctx: CallContext) -> float:
        timeout = ctx.timeout_s if ctx.timeout_s is not None else self.settings.default_timeout_s
        if timeout <= 0:
            raise DeadlineExceeded("the request's deadline had already passed")
        return min(timeout, self.settings.max_timeout_s)

    async def _run(self, method: str, kind: str, payload: Any, deadline: float) -> JobOutcome:
        """One pool job; a worker that crashes under it gets the job retried once."""
        try:
            outcome = await self.pool.run(kind, payload, deadline=deadline)
        except WorkerCrashed as exc:
            self.metrics.retries.labels(method).inc()
            log.warning("retrying a job after a worker crash", extra={"reason": exc.message})
            outcome = await self.pool.run(kind, payload, deadline=deadline)
        self.metrics.queue_wait.labels(method).observe(outcome.queue_wait_s)
        self.metrics.compute.labels(method).observe(outcome.compute_s)
        self.metrics.rollouts.labels(method).inc(outcome.rollouts)
        return outcome

    async def _stability(self, query: StabilityQuery, deadline: float) -> dict[str, Any]:
        outcome = await self._run("stability", "stability", query, deadline)
        return outcome.result.to_dict()

    async def _evaluate(
        self, query: ActionQuery, points: np.ndarray, deadline: float
    ) -> tuple[np.ndarray, float, Routes]:
        """Φ of every point, its ESS and routes (see :meth:`_parts`)."""
        return merge_parts(await self._parts(query, points, deadline))

    async def _outcomes(self, query: ActionQuery, points: np.ndarray, deadline: float) -> Outcomes:
        """Per-sample verdicts of every point (one adaptive batch), over the pool."""
        return merge_outcomes(await self._parts(query, points, deadline))

    async def _parts(
        self, query: ActionQuery, points: np.ndarray, deadline: float
    ) -> list[CandidatePart]:
        """Every point scored, the work spread over the pool (same draws in every share).

        Every worker draws the same samples and screens all of them (cheap); the start
        states left to PyBullet go to whichever worker asks next (``deal.py``), so the
        workers finish together wherever the costly states fall among the points.
        """
        parts = self.pool.size
        with self.pool.counters.deal(parts) as shares:
            results = await self._run_shares(query, points, shares, deadline)
        if not covers(results):
            # a worker crashed under its share and the retry found the deal taken (the
            # states that worker had taken are lost), or a dead worker left the slot's
            # lock taken: score the whole evaluation again with a fixed deal
            log.warning("a share was lost with its worker; scoring again with a fixed deal")
            results = await self._run_shares(query, points, fixed_deal(parts), deadline)
        return results

    async def _run_shares(
        self, query: ActionQuery, points: np.ndarray, shares: list[Any], deadline: float
    ) -> list[CandidatePart]:
        tasks = [
            asyncio.ensure_future(
                self._run("next_best_action", "candidates", (query, points, share), deadline)
            )
            for share in shares
        ]
        try:
            # the first failure fails the request: cancel the other parts at once, so
            # their workers are freed instead of computing an answer nobody reads
            await asyncio.wait(tasks, return_when=asyncio.FIRST_EXCEPTION)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
        failed = [t for t in tasks if not t.cancelled() and t.exception() is not None]
        if failed:  # the first real failure, not the CancelledError of a sibling we stopped
            raise failed[0].exception()  # type: ignore[misc]
        return [task.result().result for task in tasks]

    async def _next_best_action(self, query: ActionQuery, deadline: float) -> dict[str, Any]:
        if query.adaptive:
            return await self._next_best_action_adaptive(query, deadline)
        started = time.perf_counter()
        grid, points = action_points(query)
        unique, inverse = distinct(points)
        p_unique, ess, routes = await self._evaluate(query, unique, deadline)
        p_points = p_unique[inverse]
        selection, p_action = choose(query, grid, points, p_points)
        if p_action is None:
            p_extra, _, extra = await self._evaluate(
                query, np.array([selection.action_xy]), deadline
            )
            p_action, routes = float(p_extra[0]), routes + extra
        result = assemble(
            query, grid, p_points, selection, p_action, ess=ess, routes=routes, started=started
        )
        return result.to_dict()

    async def _next_best_action_adaptive(
        self, query: ActionQuery, deadline: float
    ) -> dict[str, Any]:
        """``decide_adaptive`` with the pool as the sampler: each batch is one split
        evaluation of the points still in play."""
        started = time.perf_counter()
        plan = adaptive_plan(
            query.samples, self.defaults.adaptive_confidence, self.defaults.adaptive_margin
        )
        grid, points, unique, inverse, in_rule = adaptive_points(query)
        allocation = Allocation(query, unique, in_rule, plan)
        while (request := allocation.request()) is not None:
            batch = unique[request.point_indices]
            allocation.record(request, await self._outcomes(request.query, batch, deadline))
        estimate = allocation.estimate()
        p_points = estimate.p_stable[inverse]
        selection, p_action = choose(query, grid, points, p_points)
        routes = estimate.routes
        if p_action is None:
            # the centroid on the candidates' batches up to N, evaluated concurrently
            xy = np.array([selection.action_xy])
            outcomes = await asyncio.gather(
                *(self._outcomes(q, xy, deadline) for q in centroid_queries(query, estimate))
            )
            p_action = pooled_mean(outcomes)
            routes = sum((o.routes for o in outcomes), routes)
        result = assemble_adaptive(
            query,
            grid,
            p_points,
            selection,
            p_action,
            estimate,
            inverse,
            routes=routes,
            started=started,
        )
        return result.to_dict()
