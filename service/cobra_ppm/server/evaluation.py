"""Running a parsed query on the worker pool: one job, or a next-best-action split.

Each function returns the answer (a dict of SPEC §6) with the :class:`Spent` of the
jobs behind it, so the caller records metrics and feeds the admission cost model
from what comes back, not from state left on an object.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from cobra_ppm.core import counterfactual as cf
from cobra_ppm.core.adaptive import Allocation, Outcomes, RelevantDraws, Triage
from cobra_ppm.core.physics import Routes
from cobra_ppm.core.queries import ActionQuery, CounterfactualQuery, StabilityQuery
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
    query_plan,
)
from cobra_ppm.errors import WorkerCrashed
from cobra_ppm.server.deal import fixed_deal
from cobra_ppm.server.pool import JobOutcome, WorkerPool

log = logging.getLogger("cobra_ppm.evaluation")


@dataclass
class Spent:
    """What a request's jobs cost: worker compute (pool-seconds), queueing, rollouts."""

    compute_s: float = 0.0
    queue_wait_s: float = 0.0
    rollouts: int = 0
    retries: int = 0

    def add(self, outcome: JobOutcome) -> None:
        self.compute_s += outcome.compute_s
        self.queue_wait_s = max(self.queue_wait_s, outcome.queue_wait_s)
        self.rollouts += outcome.rollouts


@dataclass(frozen=True)
class PoolCall:
    """Where a request's jobs go and until when, with the request id for the worker's log
    and the jobs' place in the pool's queue (``admission.due_at``)."""

    pool: WorkerPool
    deadline: float
    request_id: str | None = None
    priority: float = 0.0


async def run_job(call: PoolCall, kind: str, payload: Any, spent: Spent) -> JobOutcome:
    """One pool job; a worker that crashes under it gets the job retried once."""
    try:
        outcome = await call.pool.run(
            kind,
            payload,
            deadline=call.deadline,
            request_id=call.request_id,
            priority=call.priority,
        )
    except WorkerCrashed as exc:
        spent.retries += 1
        log.warning(
            "retrying a job after a worker crash",
            extra={"reason": exc.message, "request_id": call.request_id},
        )
        outcome = await call.pool.run(
            kind,
            payload,
            deadline=call.deadline,
            request_id=call.request_id,
            priority=call.priority,
        )
    spent.add(outcome)
    return outcome


async def stability(call: PoolCall, query: StabilityQuery, spent: Spent) -> dict[str, Any]:
    outcome = await run_job(call, "stability", query, spent)
    answer: dict[str, Any] = outcome.result.to_dict()
    return answer


# one evaluation of a job: a query's draws for some points, with an adaptive batch's
# triage (None: simulate every ambiguous sample)
Evaluation = tuple[ActionQuery, np.ndarray, Triage | RelevantDraws | None]


async def _run_shares(
    call: PoolCall,
    evaluations: Sequence[Evaluation],
    shares: Sequence[Sequence[Any]],
    spent: Spent,
) -> list[list[CandidatePart]]:
    """One job per worker (``shares[k]``: its share of each evaluation); the parts of
    each evaluation, in order."""
    tasks = [
        asyncio.ensure_future(
            run_job(
                call,
                "candidates",
                tuple(
                    (q, points, share, triage)
                    for (q, points, triage), share in zip(evaluations, mine, strict=True)
                ),
                spent,
            )
        )
        for mine in shares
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
    per_job = [task.result().result for task in tasks]
    return [[parts[e] for parts in per_job] for e in range(len(evaluations))]


async def candidates(
    call: PoolCall, query: ActionQuery, points: np.ndarray, spent: Spent
) -> tuple[np.ndarray, float, Routes]:
    """Φ of every point, its ESS and routes (see :func:`_parts`)."""
    return merge_parts((await _parts(call, [(query, points, None)], spent))[0])


async def outcomes(
    call: PoolCall, evaluations: Sequence[Evaluation], spent: Spent
) -> list[Outcomes]:
    """Per-sample verdicts of each evaluation (adaptive batches), in one pass over the pool."""
    return [merge_outcomes(parts) for parts in await _parts(call, evaluations, spent)]


async def _parts(
    call: PoolCall, evaluations: Sequence[Evaluation], spent: Spent
) -> list[list[CandidatePart]]:
    """Every point of every evaluation scored in one job per worker (same draws in
    every share of an evaluation).

    Every worker draws the same samples and screens all of them (cheap); the start
    states left to PyBullet go to whichever worker asks next (``deal.py``, one deal per
    evaluation), so the workers finish together wherever the costly states fall.
    """
    parts = call.pool.size
    with contextlib.ExitStack() as stack:
        deals = [stack.enter_context(call.pool.counters.deal(parts)) for _ in evaluations]
        shares = [[deal[k] for deal in deals] for k in range(parts)]
        results = await _run_shares(call, evaluations, shares, spent)
    if not all(covers(r) for r in results):
        # a worker crashed under its share and the retry found the deal taken (the
        # states that worker had taken are lost), or a dead worker left the slot's
        # lock taken: score the whole evaluation again with a fixed deal
        log.warning("a share was lost with its worker; scoring again with a fixed deal")
        fixed = [[spec] * len(evaluations) for spec in fixed_deal(parts)]
        results = await _run_shares(call, evaluations, fixed, spent)
    return results


async def next_best_action(call: PoolCall, query: ActionQuery, spent: Spent) -> dict[str, Any]:
    if query.adaptive:
        return await adaptive_next_best_action(call, query, spent)
    started = time.perf_counter()
    grid, points = action_points(query)
    unique, inverse = distinct(points)
    p_unique, ess, routes = await candidates(call, query, unique, spent)
    p_points = p_unique[inverse]
    selection, p_action = choose(query, grid, points, p_points)
    if p_action is None:
        p_extra, _, extra = await candidates(call, query, np.array([selection.action_xy]), spent)
        p_action, routes = float(p_extra[0]), routes + extra
    result = assemble(
        query, grid, p_points, selection, p_action, ess=ess, routes=routes, started=started
    )
    answer: dict[str, Any] = result.to_dict()
    return answer


async def adaptive_next_best_action(
    call: PoolCall, query: ActionQuery, spent: Spent
) -> dict[str, Any]:
    """``decide_adaptive`` with the pool as the sampler: each batch is one split
    evaluation of the points still in play."""
    started = time.perf_counter()
    grid, points, unique, inverse, in_rule = adaptive_points(query)
    allocation = Allocation(query, unique, in_rule, query_plan(query))
    while (request := allocation.request()) is not None:
        batch = (request.query, unique[request.point_indices], allocation.triage(request))
        allocation.record(request, (await outcomes(call, [batch], spent))[0])
    estimate = allocation.estimate()
    p_points = estimate.p_stable[inverse]
    selection, p_action = choose(query, grid, points, p_points)
    routes = estimate.routes
    if p_action is None:
        # the centroid on the candidates' batches up to N, every batch in one pass
        xy = np.array([selection.action_xy])
        evaluations = [(q, xy, None) for q in centroid_queries(query, estimate)]
        found = await outcomes(call, evaluations, spent)
        p_action = pooled_mean(found)
        routes = sum((o.routes for o in found), routes)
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
    answer: dict[str, Any] = result.to_dict()
    return answer


async def counterfactual(
    call: PoolCall, query: CounterfactualQuery, spent: Spent
) -> dict[str, Any]:
    """:func:`cobra_ppm.core.counterfactual.answer` with the pool: the evidence and the
    cause worlds as one job each, the grid split over every worker like a next-best
    action's (only the draws that carry weight go to the engine)."""
    started = time.perf_counter()
    drawn, routes = query.samples, Routes()
    while True:
        evidence = (await run_job(call, "cf_evidence", (query, drawn), spent)).result
        routes = routes + evidence.routes
        found = cf.posterior(evidence)
        more = cf.more_samples(query, drawn, found)
        if more is None:
            break
        drawn = more
    if found.ess < query.min_ess:
        result = replace(cf.unsupported(query, evidence, found, started), routes=routes)
        return dict(result.to_dict())
    base = replace(query.base, samples=drawn)
    _, unique, _ = cf.points_of(base)
    (grid,) = await outcomes(call, [(base, unique, RelevantDraws(found.relevant))], spent)
    twins = (await run_job(call, "cf_twins", (query, drawn, found.relevant), spent)).result
    routes = routes + grid.routes + twins.routes
    result = cf.assemble(query, evidence, found, grid, twins, started, routes)
    return dict(result.to_dict())
