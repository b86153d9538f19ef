"""RetryPolicy arithmetic: exponential growth, jitter bounds, Retry-After, deadline."""

from __future__ import annotations

import random

import pytest

from cobra_ppm_client import InvalidArgument, Overloaded, RetryPolicy, Unavailable


def test_backoff_grows_exponentially_up_to_the_cap_without_jitter() -> None:
    policy = RetryPolicy(initial_backoff=0.1, multiplier=2.0, max_backoff=0.5, jitter=0.0)
    assert [policy.backoff(n) for n in (1, 2, 3, 4, 5)] == [0.1, 0.2, 0.4, 0.5, 0.5]


def test_jitter_stays_within_its_fraction() -> None:
    policy = RetryPolicy(initial_backoff=1.0, max_backoff=1.0, jitter=0.5)
    rng = random.Random(0)
    waits = [policy.backoff(1, rng) for _ in range(500)]
    assert min(waits) >= 0.5 and max(waits) <= 1.0
    assert max(waits) - min(waits) > 0.4  # it does spread


def test_retry_after_is_a_floor() -> None:
    policy = RetryPolicy(initial_backoff=0.01, jitter=0.0)
    assert policy.delay(Overloaded("full", retry_after=1.5), 1) == 1.5
    assert policy.delay(Overloaded("full", retry_after=0.0), 1) == 0.01


def test_gives_up_after_max_attempts_or_on_non_retryable_errors() -> None:
    policy = RetryPolicy(max_attempts=3)
    assert policy.delay(Unavailable("x"), 2) is not None
    assert policy.delay(Unavailable("x"), 3) is None
    assert policy.delay(InvalidArgument("x", field="seed"), 1) is None


def test_does_not_wait_past_the_deadline_or_a_long_retry_after() -> None:
    policy = RetryPolicy(max_retry_after=10.0)
    assert policy.delay(Overloaded("full", retry_after=2.0), 1, remaining=1.0) is None
    assert policy.delay(Overloaded("full", retry_after=11.0), 1) is None


@pytest.mark.parametrize(
    "kwargs",
    [{"max_attempts": 0}, {"jitter": 1.5}, {"multiplier": 0.5}, {"initial_backoff": -1.0}],
)
def test_invalid_policies_are_rejected(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        RetryPolicy(**kwargs)  # type: ignore[arg-type]


def test_repr_shows_the_settings() -> None:
    assert repr(RetryPolicy.none()).startswith("RetryPolicy(max_attempts=1,")
