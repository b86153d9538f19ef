"""A test-only worker entry point: the production worker's loop with a job that hangs.

``WorkerPool(settings, worker_target=hanging_worker_main)`` spawns it. The "sleep"
job ignores the cancel event, like a hang inside PyBullet; "ping" answers the pid.
It lives here, not in the production worker, so the service has no test-only job kind.
"""

from __future__ import annotations

import os
import time
from multiprocessing.connection import Connection
from multiprocessing.synchronize import Event
from typing import Any

from cobra_ppm.server.settings import Settings
from cobra_ppm.server.worker import Job, prepare_process, serve_jobs


def _run(job: Job) -> tuple[Any, int]:
    if job.kind == "sleep":
        time.sleep(float(job.payload))
        return None, 0
    if job.kind == "ping":
        return os.getpid(), 0
    raise ValueError(f"unknown job kind {job.kind!r}")


def hanging_worker_main(conn: Connection, cancel: Event, settings_json: str, counters: Any) -> None:
    prepare_process(Settings.model_validate_json(settings_json).log_level)
    serve_jobs(conn, _run)
