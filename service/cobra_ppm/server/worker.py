"""The worker process: one headless PyBullet client and the model, answering jobs.

Started with the ``spawn`` method (PyBullet is not fork-safe once connected), torch
limited to one thread. It talks to the server over a pipe:

    server -> worker   (job_id, kind, payload)
                       kind: "stability" | "candidates" | "ping" | "sleep" (test) | "stop"
                       ("candidates" payload: query, points, share spec; see deal.py)
    worker -> server   ("ready", pid)                once, after a warm-up query
                       (job_id, "ok", result, compute_s, rollouts)
                       (job_id, "error", PortableError | str, compute_s, 0)

Domain errors cross the pipe as a :data:`PortableError` tuple, not pickled: an
exception whose ``__init__`` takes other arguments than ``args`` (``InvalidInput``)
does not survive unpickling, and a reply the server cannot read would leave the
request waiting.

A job is cancelled through a shared event the simulator checks between rollouts;
a cancelled job answers with a DeadlineExceeded error and the worker takes the
next job at once.
"""

from __future__ import annotations

import os
import signal
import time
import traceback
from multiprocessing.connection import Connection
from multiprocessing.synchronize import Event
from typing import Any

JobMessage = tuple[int, str, Any]
# (class name, message, field, retry_after): rebuilt by the pool into the same class
PortableError = tuple[str, str, str | None, float | None]


def portable(error: Any) -> PortableError:
    """A domain error as plain values that always unpickle."""
    return (type(error).__name__, error.message, error.field, getattr(error, "retry_after", None))


def worker_main(conn: Connection, cancel: Event, settings_json: str, counters: Any) -> None:
    """Entry point of a worker process."""
    # Own process group: a signal sent to the server's group (Ctrl-C, `timeout`, an init
    # system) reaches the server only, which drains and then stops us. If the server
    # dies outright, our pipe closes and we exit.
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import torch

    torch.set_num_threads(1)
    from cobra_ppm.core.reasoner import Reasoner
    from cobra_ppm.core.types import Block, Tower
    from cobra_ppm.errors import CobraError
    from cobra_ppm.server.deal import share_from_spec
    from cobra_ppm.server.settings import Settings

    settings = Settings.model_validate_json(settings_json)
    # every rollout checks the cancel event between start states
    reasoner = Reasoner(
        defaults=settings.defaults(),
        physics=settings.physics(),
        mode=settings.mode,
        interrupt=cancel.is_set,
    )
    # warm-up: connects PyBullet and runs the model once, so "ready" means answering
    reasoner.stability(Tower((Block((0.0, 0.0, 0.0375)),)), samples=2, seed=0)
    conn.send(("ready", os.getpid()))

    while True:
        try:
            job_id, kind, payload = conn.recv()
        except (EOFError, OSError):
            break  # the server went away
        if kind == "stop":
            break
        started = time.perf_counter()
        try:
            if kind == "stability":
                result: Any = reasoner.run_stability(payload)
                rollouts = result.rollouts
            elif kind == "candidates":
                query, points, spec = payload
                share = share_from_spec(spec, counters)
                result = reasoner.candidate_part(query, points, share)
                rollouts = result.rollouts
            elif kind == "ping":
                result, rollouts = os.getpid(), 0
            elif kind == "sleep":  # test hook: a job that hangs
                time.sleep(float(payload))
                result, rollouts = None, 0
            else:
                raise ValueError(f"unknown job kind {kind!r}")
            reply: tuple[Any, ...] = (job_id, "ok", result, time.perf_counter() - started, rollouts)
        except CobraError as exc:
            reply = (job_id, "error", portable(exc), time.perf_counter() - started, 0)
        except Exception:  # a bug: report it, keep serving
            reply = (job_id, "error", traceback.format_exc(), time.perf_counter() - started, 0)
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            break
    close = getattr(reasoner, "close", None)
    if close is not None:
        close()
