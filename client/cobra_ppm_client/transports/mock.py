"""A transport without a network, for tests: a function answers each attempt.

Example::

    >>> from cobra_ppm_client import Client, MockTransport, Unavailable, RetryPolicy
    >>> answers = iter([Unavailable("starting"), {"version": "0.1.0"}])
    >>> def handler(method, body, deadline, request_id):
    ...     answer = next(answers)
    ...     if isinstance(answer, Exception):
    ...         raise answer
    ...     return answer
    >>> mock = MockTransport(handler)
    >>> Client(mock, retry=RetryPolicy(initial_backoff=0.0)).info()
    {'version': '0.1.0'}
    >>> [call.method for call in mock.calls]
    ['info', 'info']
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional

Handler = Callable[[str, Dict[str, Any], Optional[float], str], Dict[str, Any]]


class Attempt(NamedTuple):
    """What one attempt sent: the arguments of ``call``."""

    method: str
    body: Dict[str, Any]
    deadline: Optional[float]
    request_id: str


class _Recorder:
    def __init__(self, handler: Handler, *, ready: bool = True) -> None:
        self.handler = handler
        self.calls: List[Attempt] = []
        self.closed = False
        self._ready = ready

    def _answer(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        attempt = Attempt(method, dict(body), deadline, request_id)
        self.calls.append(attempt)
        return self.handler(*attempt)


class MockTransport(_Recorder):
    """``handler(method, body, deadline, request_id)`` answers (or raises) for each attempt;
    ``calls`` records the attempts in order."""

    def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        return self._answer(method, body, deadline, request_id)

    def ready(self, timeout: float) -> bool:
        return self._ready

    def close(self) -> None:
        self.closed = True


class AsyncMockTransport(_Recorder):
    """The asynchronous twin of :class:`MockTransport` (the handler stays a plain function)."""

    async def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]:
        return self._answer(method, body, deadline, request_id)

    async def ready(self, timeout: float) -> bool:
        return self._ready

    async def aclose(self) -> None:
        self.closed = True
