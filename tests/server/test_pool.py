"""The pool's queue: cheap jobs first, then earliest deadline; a job past its deadline is dropped.

A real pool of one spawned test worker ("sleep" holds the worker, "ping" answers its
pid). The order is decided while the worker sleeps 2 s, so it does not depend on how
fast the machine is: every job below is queued within microseconds of the sleep.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import pytest

from cobra_ppm.errors import DeadlineExceeded
from cobra_ppm.server.pool import PoolHooks, WorkerPool
from cobra_ppm.server.settings import Settings
from tests.reliability.hanging_worker import hanging_worker_main


def test_waiting_jobs_run_cheap_first_then_by_deadline_and_late_ones_are_dropped() -> None:
    async def scenario() -> dict[str, Any]:
        drops: list[int] = []
        settings = Settings(workers=1, start_timeout_s=90)
        pool = WorkerPool(settings, PoolHooks(on_drop=lambda: drops.append(1)), hanging_worker_main)
        await pool.start()
        order: list[str] = []

        async def ping(name: str, priority: float, within_s: float) -> None:
            deadline = time.monotonic() + within_s
            await pool.run("ping", None, deadline=deadline, priority=priority)
            order.append(name)

        try:
            holder = asyncio.ensure_future(pool.run("sleep", 2.0, deadline=time.monotonic() + 60))
            await asyncio.sleep(0)  # the sleep job has the worker
            jobs = [
                asyncio.ensure_future(ping("dear, patient", 9, 60)),
                asyncio.ensure_future(ping("dear, urgent", 9, 30)),
                asyncio.ensure_future(ping("cheap", 4, 60)),
                asyncio.ensure_future(ping("expires while waiting", 0, 0.2)),
            ]
            await asyncio.sleep(0)
            waiting = pool.waiting
            results = await asyncio.gather(holder, *jobs, return_exceptions=True)
        finally:
            await pool.stop()
        return {
            "waiting": waiting,
            "order": order,
            "expired": results[-1],
            "dropped": pool.dropped,
            "hook_drops": len(drops),
        }

    facts = asyncio.run(scenario())
    assert facts["waiting"] == 4
    assert facts["order"] == ["cheap", "dear, urgent", "dear, patient"]
    assert isinstance(facts["expired"], DeadlineExceeded)
    assert "the job was not run" in facts["expired"].message
    assert facts["dropped"] == 1 and facts["hook_drops"] == 1


def test_a_caller_that_goes_away_while_waiting_leaves_the_worker_to_the_next_job() -> None:
    async def scenario() -> list[str]:
        pool = WorkerPool(
            Settings(workers=1, start_timeout_s=90), worker_target=hanging_worker_main
        )
        await pool.start()
        done: list[str] = []
        try:
            holder = asyncio.ensure_future(pool.run("sleep", 1.0, deadline=time.monotonic() + 60))
            await asyncio.sleep(0)
            gone = asyncio.ensure_future(pool.run("ping", None, deadline=time.monotonic() + 60))
            await asyncio.sleep(0)
            gone.cancel()
            await holder
            await pool.run("ping", None, deadline=time.monotonic() + 60)
            done.append("next job ran")
            with pytest.raises(asyncio.CancelledError):
                await gone
            done.append(f"waiting {pool.waiting}")
        finally:
            await pool.stop()
        return done

    assert asyncio.run(scenario()) == ["next job ran", "waiting 0"]
