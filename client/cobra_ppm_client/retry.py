"""Retry policy: jittered exponential backoff that honours ``Retry-After``.

A :class:`RetryPolicy` is a small immutable value; the clients ask it, after each
failed attempt, whether and how long to wait (:meth:`RetryPolicy.delay`). Only
errors that say "try again" are retried: :class:`~cobra_ppm_client.errors.Overloaded`
(429 / RESOURCE_EXHAUSTED), :class:`~cobra_ppm_client.errors.Unavailable`
(503 / UNAVAILABLE) and a connection that could not be made. Queries are
stateless and a seeded query gives the same numbers every time, so repeating one
is safe.

Example::

    >>> from cobra_ppm_client import RetryPolicy
    >>> policy = RetryPolicy(max_attempts=5, initial_backoff=0.05, jitter=0.0)
    >>> [round(policy.backoff(n), 3) for n in (1, 2, 3)]
    [0.05, 0.1, 0.2]
    >>> RetryPolicy.none().max_attempts
    1
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Optional

from cobra_ppm_client.errors import Overloaded, TransportError, Unavailable


@dataclass(frozen=True)
class RetryPolicy:
    """How often and how long to wait between attempts of one call.

    - ``max_attempts``: attempts in all, the first included (1 = never retry).
    - backoff before retry *n* (n = 1, 2, ...): ``min(max_backoff,
      initial_backoff * multiplier ** (n - 1))``, scaled by a random factor in
      ``[1 - jitter, 1]`` so that many robots backing off together spread out.
    - a server's ``Retry-After`` is a floor: the wait is at least that long. A
      ``Retry-After`` beyond ``max_retry_after`` seconds is not waited for: the
      error is raised instead.
    - a call's deadline bounds everything: no retry starts that would begin after it.
    """

    max_attempts: int = 3
    initial_backoff: float = 0.1
    max_backoff: float = 2.0
    multiplier: float = 2.0
    jitter: float = 0.5
    max_retry_after: float = 30.0

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError("max_attempts must be at least 1")
        if self.initial_backoff < 0 or self.max_backoff < 0 or self.max_retry_after < 0:
            raise ValueError("backoff times must not be negative")
        if self.multiplier < 1:
            raise ValueError("multiplier must be at least 1")
        if not 0.0 <= self.jitter <= 1.0:
            raise ValueError("jitter must be between 0 and 1")

    @classmethod
    def none(cls) -> RetryPolicy:
        """A policy that never retries (load tests use it, to count every rejection)."""
        return cls(max_attempts=1)

    @staticmethod
    def is_retryable(error: BaseException) -> bool:
        """True for the errors that mean "the same request may succeed later"."""
        if isinstance(error, (Overloaded, Unavailable)):
            return True
        return isinstance(error, TransportError) and error.connect

    def backoff(self, retry: int, rng: Optional[random.Random] = None) -> float:
        """The jittered wait before retry number ``retry`` (1-based), ignoring Retry-After."""
        base = min(self.max_backoff, self.initial_backoff * self.multiplier ** (retry - 1))
        factor = 1.0 - self.jitter * (rng or random).random()
        return base * factor

    def delay(
        self,
        error: BaseException,
        attempt: int,
        *,
        remaining: Optional[float] = None,
        rng: Optional[random.Random] = None,
    ) -> Optional[float]:
        """Seconds to wait after failed attempt number ``attempt`` (1-based), or None to give up.

        ``remaining`` is what is left of the call's deadline, in seconds (None: no deadline).
        """
        if attempt >= self.max_attempts or not self.is_retryable(error):
            return None
        wait = self.backoff(attempt, rng)
        retry_after = getattr(error, "retry_after", None)
        if retry_after is not None:
            if retry_after > self.max_retry_after:
                return None
            wait = max(wait, retry_after)
        if remaining is not None and wait >= remaining:
            return None
        return wait
