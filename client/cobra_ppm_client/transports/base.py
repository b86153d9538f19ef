"""The transport seam: one attempt of one call, ``call(method, body, deadline, request_id)``.

A transport turns a REST-shaped request body into the REST-shaped answer, over
whatever wire it speaks, and raises the errors of :mod:`cobra_ppm_client.errors`
(each transport maps its library's exceptions once, in one context manager).
:class:`~cobra_ppm_client.Client` and :class:`~cobra_ppm_client.AsyncClient` do
everything else (typed requests and results, deadlines, retries) the same way over
any transport.

``method`` is one of :data:`METHODS`; ``deadline`` is the time left for this
attempt in seconds (None: no deadline); ``request_id`` goes to the server with it.
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Protocol

STABILITY = "stability"
NEXT_BEST_ACTION = "next_best_action"
COUNTERFACTUAL = "counterfactual"
INFO = "info"
METHODS = (STABILITY, NEXT_BEST_ACTION, COUNTERFACTUAL, INFO)


class Transport(Protocol):
    """A blocking transport, such as :class:`HttpTransport` or :class:`GrpcTransport`."""

    def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]: ...

    def ready(self, timeout: float) -> bool: ...

    def close(self) -> None: ...


class AsyncTransport(Protocol):
    """An asynchronous transport (:class:`AsyncHttpTransport`, :class:`AsyncGrpcTransport`)."""

    async def call(
        self, method: str, body: Mapping[str, Any], deadline: Optional[float], request_id: str
    ) -> Dict[str, Any]: ...

    async def ready(self, timeout: float) -> bool: ...

    async def aclose(self) -> None: ...
