"""A pool of two spawned processes for the fast-against-reference cases that are pure CPU
in this process (tests/core/test_envelope.py, test_scenes.py): the suite runs in one
thread, so the second core idles through them otherwise. Each module submits all its
cases at once; each test waits for its own. The same functions, seeds and sizes as run
in line: the answers are a function of those alone."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

import pytest


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def cpu_pool() -> Iterator[ProcessPoolExecutor]:
    pool = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), initializer=_one_thread)
    try:
        yield pool
    finally:
        pool.shutdown(cancel_futures=True)
