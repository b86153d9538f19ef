"""What every call shares: its deadline, its request id and the retry loop around attempts.

A transport makes one attempt; the loop around attempts (deadline bookkeeping,
which errors to retry, how long to wait) lives here once, in a synchronous and an
asynchronous flavour.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
import uuid
from typing import Awaitable, Callable, Optional, TypeVar

from cobra_ppm_client.errors import CobraClientError, DeadlineExceeded
from cobra_ppm_client.retry import RetryPolicy

log = logging.getLogger("cobra_ppm_client")

T = TypeVar("T")

# An attempt: (seconds left of the call's deadline or None, request id) -> answer.
# (Optional, not "Optional[X]": these aliases are evaluated at run time, on Python 3.8 too.)
Attempt = Callable[[Optional[float], str], T]
AsyncAttempt = Callable[[Optional[float], str], Awaitable[T]]


def new_request_id() -> str:
    return uuid.uuid4().hex


def timeout_ms(remaining: float) -> str:
    """The ``x-timeout-ms`` header value for ``remaining`` seconds (at least 1 ms)."""
    return str(max(1, math.ceil(remaining * 1000.0)))


def auth_value(api_key: str) -> str:
    return f"Bearer {api_key}"


class Deadline:
    """The absolute end of one call, from a timeout in seconds (None: no deadline)."""

    def __init__(self, timeout: Optional[float]) -> None:
        if timeout is not None and timeout <= 0:
            raise ValueError("timeout must be positive (or None for no deadline)")
        self.timeout = timeout
        self._end = None if timeout is None else time.monotonic() + timeout

    def remaining(self) -> Optional[float]:
        return None if self._end is None else self._end - time.monotonic()

    def expired_error(self, request_id: str) -> DeadlineExceeded:
        return DeadlineExceeded(
            f"deadline of {self.timeout:.3f} s exceeded before an answer", request_id=request_id
        )


def call_with_retries(
    attempt: Attempt[T],
    *,
    timeout: Optional[float],
    retry: RetryPolicy,
    request_id: Optional[str] = None,
    sleep: Callable[[float], None] = time.sleep,
) -> T:
    """Run ``attempt`` until it answers, retrying as ``retry`` allows within ``timeout``."""
    deadline = Deadline(timeout)
    request_id = request_id or new_request_id()
    number = 0
    while True:
        number += 1
        remaining = deadline.remaining()
        if remaining is not None and remaining <= 0:
            raise deadline.expired_error(request_id)
        try:
            return attempt(remaining, request_id)
        except CobraClientError as error:
            wait = retry.delay(error, number, remaining=deadline.remaining())
            if wait is None:
                raise
            _log_retry(error, number, wait, request_id)
        sleep(wait)


async def async_call_with_retries(
    attempt: AsyncAttempt[T],
    *,
    timeout: Optional[float],
    retry: RetryPolicy,
    request_id: Optional[str] = None,
) -> T:
    """The asynchronous twin of :func:`call_with_retries`."""
    deadline = Deadline(timeout)
    request_id = request_id or new_request_id()
    number = 0
    while True:
        number += 1
        remaining = deadline.remaining()
        if remaining is not None and remaining <= 0:
            raise deadline.expired_error(request_id)
        try:
            return await attempt(remaining, request_id)
        except CobraClientError as error:
            wait = retry.delay(error, number, remaining=deadline.remaining())
            if wait is None:
                raise
            _log_retry(error, number, wait, request_id)
        await asyncio.sleep(wait)


def _log_retry(error: CobraClientError, number: int, wait: float, request_id: str) -> None:
    log.info(
        "attempt %d of request %s failed (%s: %s); retrying in %.3f s",
        number,
        request_id,
        type(error).__name__,
        error,
        wait,
    )
