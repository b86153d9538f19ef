"""The worker process: one headless PyBullet client and the model, answering jobs.

Started with the ``spawn`` method (PyBullet is not fork-safe once connected), torch
limited to one thread. It talks to the server over a pipe in three messages:

    server -> worker   Job(job_id, kind, payload, request_id)
                       kind: "stability" | "candidates" | "cf_evidence" | "cf_twins"
                             | "ping" | "stop"
                       ("candidates" payload: one or more evaluations, each
                        (query, points, share spec, adaptive triage or None); the
                        reply holds one part per evaluation; see core/split.py)
    worker -> server   Ready(pid)          once, after a warm-up query
                       Reply(job_id, ...)  one per job: a result or an error

A domain error crosses the pipe as the exception itself (every
:class:`~cobra_ppm.errors.CobraError` pickles through its ``__reduce__``); any other
exception is a bug and crosses as its formatted traceback.

A job is cancelled through a shared event the simulator checks between rollouts;
a cancelled job answers with a DeadlineExceeded error and the worker takes the
next job at once.

The worker logs JSON lines to stderr like the server, each carrying the request id
of the job it is computing. PyBullet's build banner (printed from C when it is
imported, during the warm-up) is silenced, so the log stays JSON lines only.
"""

from __future__ import annotations

import contextvars
import logging
import os
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.synchronize import Event
from typing import Any

from cobra_ppm.errors import CobraError

log = logging.getLogger("cobra_ppm.worker")

# the request id of the job being computed, added to every log record of the worker
current_request_id: contextvars.ContextVar[str | None] = contextvars.ContextVar(
    "current_request_id", default=None
)


@dataclass(frozen=True)
class Job:
    job_id: int
    kind: str
    payload: Any = None
    request_id: str | None = None


@dataclass(frozen=True)
class Ready:
    pid: int


@dataclass(frozen=True)
class Reply:
    job_id: int
    result: Any = None
    # a domain error (the exception itself) or a bug (its formatted traceback)
    error: CobraError | str | None = None
    compute_s: float = 0.0
    rollouts: int = 0


# a job's computation: (result, rollouts)
JobRunner = Callable[[Job], tuple[Any, int]]


class _RequestIdFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        request_id = current_request_id.get()
        if request_id is not None and not hasattr(record, "request_id"):
            record.request_id = request_id
        return True


def prepare_process(log_level: str) -> None:
    """Process set-up every worker entry point does first: signals and JSON logs."""
    from cobra_ppm.server.logging import configure_logging

    # Own process group: a signal sent to the server's group (Ctrl-C, `timeout`, an init
    # system) reaches the server only, which drains and then stops us. If the server
    # dies outright, our pipe closes and we exit.
    os.setpgrp()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    configure_logging(log_level)
    for handler in logging.getLogger().handlers:
        handler.addFilter(_RequestIdFilter())


def serve_jobs(conn: Connection, run: JobRunner) -> None:
    """Answer jobs from ``conn`` with ``run`` until "stop" or the server goes away."""
    conn.send(Ready(os.getpid()))
    while True:
        try:
            job: Job = conn.recv()
        except (EOFError, OSError):
            break  # the server went away
        if job.kind == "stop":
            break
        token = current_request_id.set(job.request_id)
        started = time.perf_counter()
        try:
            result, rollouts = run(job)
            reply = Reply(job.job_id, result, None, time.perf_counter() - started, rollouts)
        except CobraError as exc:
            reply = Reply(job.job_id, None, exc, time.perf_counter() - started)
        except Exception:  # a bug: report it, keep serving
            log.exception("job failed", extra={"kind": job.kind})
            reply = Reply(job.job_id, None, traceback.format_exc(), time.perf_counter() - started)
        log.debug(
            "job",
            extra={
                "kind": job.kind,
                "compute_ms": round(reply.compute_s * 1e3, 3),
                "rollouts": reply.rollouts,
                "status": "ok" if reply.error is None else "error",
            },
        )
        current_request_id.reset(token)
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            break


def worker_main(conn: Connection, cancel: Event, settings_json: str, counters: Any) -> None:
    """Entry point of a worker process."""
    from cobra_ppm.server.startup import without_gc

    # imports and warm-up without the cyclic collector, then frozen (server/startup.py)
    with without_gc():
        from cobra_ppm.server.logging import c_output_silenced
        from cobra_ppm.server.settings import Settings

        settings = Settings.model_validate_json(settings_json)
        prepare_process(settings.log_level)
        import torch

        torch.set_num_threads(1)
        from cobra_ppm.core.reasoner import Reasoner
        from cobra_ppm.core.split import share_from_spec
        from cobra_ppm.core.types import Block, Tower

        # PyBullet prints a banner from C when first imported; import it here, silenced,
        # rather than at the first rollout (the warm-up may screen every sample)
        with c_output_silenced():
            import pybullet  # noqa: F401

            # every rollout checks the cancel event between start states
            reasoner = Reasoner(
                defaults=settings.defaults(),
                physics=settings.physics(),
                mode=settings.mode,
                interrupt=cancel.is_set,
            )
            # warm-up: runs the model once, so "ready" means answering
            reasoner.stability(Tower((Block((0.0, 0.0, 0.0375)),)), samples=2, seed=0)

    def run(job: Job) -> tuple[Any, int]:
        if job.kind == "stability":
            result: Any = reasoner.run_stability(job.payload)
            return result, result.rollouts
        if job.kind == "candidates":
            parts = tuple(
                reasoner.candidate_part(query, points, share_from_spec(spec, counters), triage)
                for query, points, spec, triage in job.payload
            )
            return parts, sum(part.rollouts for part in parts)
        if job.kind == "cf_evidence":  # (query, samples)
            evidence = reasoner.counterfactual_evidence(*job.payload)
            return evidence, evidence.routes.total
        if job.kind == "cf_twins":  # (query, samples, relevant draws)
            twins = reasoner.counterfactual_twins(*job.payload)
            return twins, twins.routes.total
        if job.kind == "ping":
            return os.getpid(), 0
        raise ValueError(f"unknown job kind {job.kind!r}")

    try:
        serve_jobs(conn, run)
    finally:
        close = getattr(reasoner, "close", None)
        if close is not None:
            close()
