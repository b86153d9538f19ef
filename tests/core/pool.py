"""Queue a module's cases on the session's two-process pool (``cpu_pool``, conftest)."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any


def submit_all(
    pool: ProcessPoolExecutor, fn: Callable[..., Any], cases: list[str], **kwargs: Any
) -> dict[str, Future[Any]]:
    """``fn(case, 1, **kwargs)`` for every case, all queued now."""
    return {case: pool.submit(fn, case, 1, **kwargs) for case in cases}
