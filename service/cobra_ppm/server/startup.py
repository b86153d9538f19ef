"""Start a process without the cyclic garbage collector, then freeze what it built.

Importing torch, Pyro, PyBullet, FastAPI and grpcio allocates a few hundred thousand
long-lived objects; with the collector on, every import triggers collections that walk
all of them, and at exit the interpreter walks them once more. The server process and
each worker therefore import (and warm up) with the collector off, then move everything
they built into the permanent generation (``gc.freeze``, the pattern the ``gc`` docs give
for long-lived servers) and turn it back on: the objects a request makes are collected as
before, the imported ones are never scanned again. Measured with
``benchmarks/server_lifecycle.py``.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def without_gc() -> Iterator[None]:
    """Run the block (imports, warm-up) with the collector off; freeze what it left."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        if enabled:
            gc.enable()
