"""Admission by cost: refuse at once a request that would miss its deadline.

Counting requests does not bound the wait: a next-best-action query keeps every
worker busy, a small stability query one worker for a moment. So the admitted work
is counted in estimated pool-seconds (worker compute), and a request is refused
with :class:`Overloaded` (429 / RESOURCE_EXHAUSTED, with a ``retry_after``) when the
work ahead of it plus its own would end past its deadline:

    (backlog / workers + cost / parallelism) x slowdown  >  headroom x timeout

``parallelism`` is the number of workers the request's jobs run on at once (the
whole pool for a next-best-action split, one for stability). The cost of a request
is a running average, per method, of the measured compute per unit of work
(samples x blocks, times the grid's cells for a next-best-action query), so it
follows the machine: slower under contention, faster when alone. ``slowdown`` is a
running average of answered requests' real latency over their prediction: it covers
what compute time does not see (pipes, pickling, the event loop, CPU taken by other
processes), so predictions stay honest when the host is busy. Both averages rise
fast and fall slowly: a wrong "too slow" costs a few refusals, a wrong "too fast" a
queue of requests that miss their deadline. A request arriving on an empty backlog
is always admitted, however large, so a heavy query on an idle server is answered
(or times out) instead of being refused for ever.

``max_inflight`` stays as a hard cap on the number of requests, and
``max_reference_inflight`` on the requests that ask for ``"mode": "reference"``
(each simulates every sample for the full horizon); a reference query's work units
are counted ``REFERENCE_WORK`` times, so it does not teach the model fast-path costs.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass
from typing import Any

from cobra_ppm.core.queries import ActionQuery, CounterfactualQuery, StabilityQuery
from cobra_ppm.errors import NotReady, Overloaded

MIN_PREDICTION_S = 0.05  # shorter predictions do not update the slowdown
REFERENCE_WORK = 100.0  # a reference-mode query against the fast path, roughly
# the cost of a work unit on each rule set against the calibrated one, before the pool
# has measured it (the robot-scene families: 2-10x on the general rule; the full horizon
# is what a reference-mode query costs); each key then learns its own average
WORLD_PRIOR = {"calibrated": 1.0, "general": 5.0, "full": REFERENCE_WORK}


def cost_key(method: str, query: StabilityQuery | ActionQuery) -> str:
    """What a query's cost is learnt under: its method and the rule set its samples take
    (``envelope.Envelope.world_of``), so a tower of bricks is not priced as the paper's
    cubes. A reference-mode query keeps the method's key: its work units already count
    ``REFERENCE_WORK`` times."""
    from cobra_ppm.core.envelope import DEFAULT_ENVELOPE
    from cobra_ppm.core.types import PhysicsConfig

    if getattr(query, "mode", None) == "reference":
        return method
    blocks = list(query.tower.blocks)
    if isinstance(query, ActionQuery):
        blocks.append(query.block)
    return f"{method}:{DEFAULT_ENVELOPE.world_of(PhysicsConfig(), query.noise, blocks)}"


# a counterfactual's worlds besides the grid: the factual one and the two causes
COUNTERFACTUAL_WORLDS = 3


def work_units(method: str, query: StabilityQuery | ActionQuery | CounterfactualQuery) -> float:
    """The size of a query in the unit the cost model prices (rollouts, roughly).

    A counterfactual is priced at the samples it asks for, on the grid and its three
    more worlds; when the evidence is rare it draws more (up to its limit), and the
    measured compute teaches the running average what that costs.
    """
    blocks = len(query.tower.blocks)
    scale = REFERENCE_WORK if getattr(query, "mode", None) == "reference" else 1.0
    if isinstance(query, CounterfactualQuery):
        length, width = query.grid
        cells = length * width + COUNTERFACTUAL_WORLDS
        return scale * query.samples * (blocks + 1) * cells
    if isinstance(query, ActionQuery):
        length, width = query.grid
        return scale * query.samples * (blocks + 1) * length * width
    return scale * query.samples * max(blocks, 1)


def _follow(old: float, measured: float, up: float, down: float) -> float:
    """A running average that rises by ``up`` and falls by ``down`` of the difference."""
    return old + (up if measured > old else down) * (measured - old)


class CostModel:
    """Pool-seconds per work unit, per method: a prior, then a running average."""

    def __init__(
        self, prior_s_per_unit: dict[str, float], smoothing: float = 0.25, rise: float = 0.5
    ) -> None:
        self.s_per_unit = dict(prior_s_per_unit)
        self.smoothing = smoothing  # how fast the average falls
        self.rise = max(rise, smoothing)  # and how fast it rises

    def _per_unit(self, key: str) -> float:
        """A method's own average, or for ``method:world`` that key's, learnt from the
        method's prior times the world's (``WORLD_PRIOR``) until measured."""
        if key not in self.s_per_unit:
            method, _, world = key.partition(":")
            self.s_per_unit[key] = self.s_per_unit[method] * WORLD_PRIOR.get(world, 1.0)
        return self.s_per_unit[key]

    def estimate(self, key: str, units: float) -> float:
        return self._per_unit(key) * units

    def observe(self, key: str, units: float, compute_s: float) -> None:
        if units <= 0 or compute_s <= 0:
            return
        old = self._per_unit(key)
        self.s_per_unit[key] = _follow(old, compute_s / units, self.rise, self.smoothing)


@dataclass
class Ticket:
    """An admitted request's place in the backlog, handed back on leaving."""

    method: str  # the cost key: method, or method:world (cost_key)
    units: float
    cost_s: float
    predicted_s: float  # before the slowdown factor
    admitted_at: float  # time.monotonic()
    reference: bool = False


class Admission:
    """The gate every request passes: readiness, the request cap and the cost bound."""

    def __init__(
        self,
        *,
        max_inflight: int,
        max_reference_inflight: int = 1,
        retry_after_s: float,
        headroom: float,
        costs: CostModel,
    ) -> None:
        self.max_inflight = max_inflight
        self.max_reference_inflight = max_reference_inflight
        self.reference_inflight = 0
        self.retry_after_s = retry_after_s
        self.headroom = headroom
        self.costs = costs
        self.draining = False
        self.inflight = 0
        self.backlog_s = 0.0  # estimated pool-seconds admitted and not answered
        self.slowdown = 1.0  # real latency / predicted, a running average
        self._idle = asyncio.Event()
        self._idle.set()

    def predicted_s(self, cost_s: float, workers: int, parallelism: int) -> float:
        """Seconds of compute ahead of and in a request of ``cost_s`` admitted now."""
        workers = max(1, workers)
        return self.backlog_s / workers + cost_s / max(1, min(parallelism, workers))

    def check_ready(self, *, serving: bool) -> None:
        """NotReady while draining or while no worker is up."""
        if self.draining or not serving:
            raise NotReady(
                "the service is draining" if self.draining else "the service is not ready"
            )

    def admit(
        self,
        method: str,
        query: Any,
        *,
        timeout_s: float,
        serving: bool,
        workers: int,
        parallelism: int,
        reference: bool = False,
    ) -> Ticket:
        """A ticket for the request, or NotReady / Overloaded at once."""
        self.check_ready(serving=serving)
        if self.inflight >= self.max_inflight:
            raise Overloaded(
                f"{self.inflight} requests in flight (limit {self.max_inflight})",
                retry_after=self.retry_after_s,
            )
        if reference and self.reference_inflight >= self.max_reference_inflight:
            raise Overloaded(
                f"{self.reference_inflight} reference-mode requests in flight (limit "
                f"{self.max_reference_inflight}); the fast mode answers without limit",
                retry_after=self.retry_after_s,
            )
        units = work_units(method, query)
        priced = getattr(query, "base", query)  # a counterfactual's perception and block
        key = cost_key(method, priced) if hasattr(priced, "tower") else method
        cost_s = self.costs.estimate(key, units)
        allowed_s = self.headroom * timeout_s
        compute_s = self.predicted_s(cost_s, workers, parallelism)
        expected_s = compute_s * self.slowdown
        if self.backlog_s > 0 and expected_s > allowed_s:
            # by then the backlog ahead of a retry has shrunk enough for it to fit
            retry_after = max(expected_s - allowed_s, cost_s / max(1, workers), 0.001)
            raise Overloaded(
                f"about {expected_s:.2f} s until an answer, past the deadline of "
                f"{timeout_s:.2f} s (x{self.headroom} headroom)",
                retry_after=retry_after,
            )
        self.inflight += 1
        self.reference_inflight += reference
        self.backlog_s += cost_s
        self._idle.clear()
        return Ticket(key, units, cost_s, compute_s, time.monotonic(), reference)

    def leave(self, ticket: Ticket, compute_s: float | None) -> None:
        """The request is answered (``compute_s`` is what it measured) or failed (None)."""
        self.inflight -= 1
        self.reference_inflight -= ticket.reference
        self.backlog_s = max(0.0, self.backlog_s - ticket.cost_s)
        if self.inflight == 0:
            self.backlog_s = 0.0  # no rounding drift survives an empty queue
            self._idle.set()
        if compute_s is None:
            return
        self.costs.observe(ticket.method, ticket.units, compute_s)
        # below ~50 ms fixed costs (HTTP, pipes) dominate and the ratio says little
        if ticket.predicted_s >= MIN_PREDICTION_S:
            ratio = (time.monotonic() - ticket.admitted_at) / ticket.predicted_s
            ratio = min(max(ratio, 0.5), 20.0)
            self.slowdown = _follow(self.slowdown, ratio, self.costs.rise, self.costs.smoothing)

    async def drain(self, timeout: float) -> bool:
        """Refuse new requests and wait for the admitted ones; True if all finished."""
        self.draining = True
        try:
            await asyncio.wait_for(self._idle.wait(), timeout)
            return True
        except TimeoutError:
            return False


def retry_after_header(seconds: float) -> str:
    """``Retry-After`` is whole seconds: round up, at least 1."""
    return str(max(1, math.ceil(seconds)))
