""":class:`Client` and :class:`AsyncClient`: the service's calls, written once over a transport.

A client builds the typed request, runs the attempts of a call through its
transport (see :mod:`cobra_ppm_client.transports`) inside the call's deadline,
retrying as its :class:`~cobra_ppm_client.RetryPolicy` allows, and parses the
answer into the typed result. Nothing here knows HTTP or gRPC: ``HttpClient`` and
``GrpcClient`` are these classes over an ``HttpTransport`` and a ``GrpcTransport``.

Example (with a server on the default port; start one with ``cobra-ppm serve``)::

    from cobra_ppm_client import Client, HttpTransport

    with Client(HttpTransport("http://127.0.0.1:8000"), timeout=60.0) as client:
        result = client.stability({"blocks": [{"position": [0, 0, 0.0375]}]}, seed=1)
        print(result.p_stable, result.ess)

The methods are defined once, in :class:`_Calls`: on a :class:`Client` they return
the result, on an :class:`AsyncClient` an awaitable of it.
"""

from __future__ import annotations

from typing import (
    Any,
    Awaitable,
    Callable,
    Dict,
    Generic,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    TypeVar,
    Union,
)

from cobra_ppm_client._call import async_call_with_retries, call_with_retries
from cobra_ppm_client.errors import ServerError
from cobra_ppm_client.models import (
    BlockLike,
    CounterfactualRequest,
    CounterfactualResult,
    NextBestActionRequest,
    NextBestActionResult,
    NoiseLike,
    PriorLike,
    StabilityRequest,
    StabilityResult,
    TargetLike,
    TowerLike,
)
from cobra_ppm_client.retry import RetryPolicy
from cobra_ppm_client.transports.base import (
    COUNTERFACTUAL,
    INFO,
    NEXT_BEST_ACTION,
    STABILITY,
    AsyncTransport,
    Transport,
)

Result = Union[StabilityResult, NextBestActionResult, CounterfactualResult]
Request = Union[StabilityRequest, NextBestActionRequest, CounterfactualRequest]
S = TypeVar("S")  # what stability() gives: the result, or an awaitable of it
N = TypeVar("N")  # what next_best_action() gives
D = TypeVar("D")  # what info() gives
T = TypeVar("T")  # the transport
Parse = Callable[[Mapping[str, Any]], Any]

# A typed request -> (transport method, parser of the answer)
_QUERIES: Dict[type, Tuple[str, Parse]] = {
    StabilityRequest: (STABILITY, StabilityResult.from_dict),
    NextBestActionRequest: (NEXT_BEST_ACTION, NextBestActionResult.from_dict),
    CounterfactualRequest: (COUNTERFACTUAL, CounterfactualResult.from_dict),
}


def parse_result(parse: Parse, body: Mapping[str, Any], request_id: str) -> Any:
    """The typed result of an answer body; a body off the contract is a :class:`ServerError`."""
    try:
        return parse(body)
    except (KeyError, TypeError, ValueError) as exc:
        raise ServerError(
            f"the server's answer does not match the contract: {exc!r}", request_id=request_id
        ) from exc


class _Calls(Generic[T, S, N, D]):
    """The service's calls, once; subclasses say how a call runs (:meth:`_query`).

    ``mode`` is ``"fast"`` (the server's default) or ``"reference"`` (every sample
    simulated for the full horizon); the other options are the wire fields of SPEC §6.
    """

    def __init__(
        self,
        transport: T,
        *,
        timeout: Optional[float] = 30.0,
        retry: Optional[RetryPolicy] = None,
    ) -> None:
        self.transport = transport
        self.timeout = timeout
        self.retry = retry if retry is not None else RetryPolicy()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.transport!r}, timeout={self.timeout!r})"

    def stability(
        self,
        tower: Optional[TowerLike] = None,
        *,
        observations: Optional[Sequence[TowerLike]] = None,
        prior: Optional[Sequence[PriorLike]] = None,
        noise: Optional[NoiseLike] = None,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
        threshold: Optional[float] = None,
        return_samples: Optional[bool] = None,
        mode: Optional[str] = None,
        timeout: Optional[float] = None,
        request_id: Optional[str] = None,
    ) -> S:
        """P(tower really stands | perceived tower): ``/v1/stability``, ``PredictStability``."""
        request = StabilityRequest(
            tower,
            noise,
            samples,
            seed,
            threshold,
            return_samples,
            mode,
            observations=observations,
            prior=prior,
        )
        return self.send(request, timeout=timeout, request_id=request_id)  # type: ignore[return-value]

    def next_best_action(
        self,
        tower: Optional[TowerLike] = None,
        *,
        observations: Optional[Sequence[TowerLike]] = None,
        prior: Optional[Sequence[PriorLike]] = None,
        block: Optional[BlockLike] = None,
        noise: Optional[NoiseLike] = None,
        grid: Optional[Tuple[int, int]] = None,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
        tau_stable: Optional[float] = None,
        tau_cluster: Optional[float] = None,
        mode: Optional[str] = None,
        adaptive: Optional[bool] = None,
        target: Optional[TargetLike] = None,
        timeout: Optional[float] = None,
        request_id: Optional[str] = None,
    ) -> N:
        """Where to place the next block: ``/v1/next-best-action``, ``SelectNextBestAction``."""
        request = NextBestActionRequest(
            tower,
            block,
            noise,
            grid,
            samples,
            seed,
            tau_stable,
            tau_cluster,
            mode,
            observations=observations,
            prior=prior,
            adaptive=adaptive,
            target=target,
        )
        return self.send(request, timeout=timeout, request_id=request_id)  # type: ignore[return-value]

    def counterfactual(
        self,
        tower: Optional[TowerLike] = None,
        *,
        action: Any,
        stood: bool,
        moved: Optional[Sequence[Union[int, str]]] = None,
        achieved: Optional[Mapping[str, Any]] = None,
        observations: Optional[Sequence[TowerLike]] = None,
        prior: Optional[Sequence[PriorLike]] = None,
        block: Optional[BlockLike] = None,
        noise: Optional[NoiseLike] = None,
        grid: Optional[Tuple[int, int]] = None,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
        mode: Optional[str] = None,
        target: Optional[TargetLike] = None,
        timeout: Optional[float] = None,
        request_id: Optional[str] = None,
    ) -> Any:
        """It fell (or stood) at ``action``: would it have stood at each grid cell?
        ``/v1/counterfactual``, ``Counterfactual``; a :class:`CounterfactualResult`."""
        request = CounterfactualRequest(
            tower,
            action,
            stood,
            moved,
            achieved,
            block,
            noise,
            grid,
            samples,
            seed,
            mode,
            observations=observations,
            prior=prior,
            target=target,
        )
        return self.send(request, timeout=timeout, request_id=request_id)

    def send(
        self,
        request: Request,
        *,
        timeout: Optional[float] = None,
        request_id: Optional[str] = None,
    ) -> Union[S, N]:
        """Send a prepared request (e.g. ``StabilityRequest.from_dict(body)``)."""
        try:
            method, parse = _QUERIES[type(request)]
        except KeyError:
            raise TypeError(
                "expected a StabilityRequest, NextBestActionRequest or CounterfactualRequest, "
                f"not {type(request)}"
            ) from None
        return self._query(method, request.to_dict(), parse, timeout, request_id)

    def info(self, *, timeout: Optional[float] = None) -> D:
        """``GET /v1/info`` / ``GetInfo``: versions, defaults, limits."""
        return self._query(INFO, {}, dict, timeout, None)

    def _deadline(self, timeout: Optional[float]) -> Optional[float]:
        return timeout if timeout is not None else self.timeout

    def _query(
        self,
        method: str,
        body: Dict[str, Any],
        parse: Parse,
        timeout: Optional[float],
        request_id: Optional[str],
    ) -> Any:
        raise NotImplementedError


class Client(_Calls[Transport, StabilityResult, NextBestActionResult, Dict[str, Any]]):
    """Blocking client over a :class:`~cobra_ppm_client.transports.base.Transport`.

    ``timeout`` is each call's deadline in seconds (None: none; a call's own
    ``timeout=`` overrides it) and bounds its retries too; ``retry`` says which
    failures are tried again and how long to wait.
    """

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the transport; safe to call twice."""
        self.transport.close()

    def ready(self, *, timeout: float = 5.0) -> bool:
        """True when the server is ready (REST ``/readyz`` 200, gRPC health SERVING); no retries."""
        return self.transport.ready(timeout)

    def _query(
        self,
        method: str,
        body: Dict[str, Any],
        parse: Parse,
        timeout: Optional[float],
        request_id: Optional[str],
    ) -> Any:
        def attempt(remaining: Optional[float], rid: str) -> Any:
            return parse_result(parse, self.transport.call(method, body, remaining, rid), rid)

        return call_with_retries(
            attempt, timeout=self._deadline(timeout), retry=self.retry, request_id=request_id
        )


class AsyncClient(
    _Calls[
        AsyncTransport,
        Awaitable[StabilityResult],
        Awaitable[NextBestActionResult],
        Awaitable[Dict[str, Any]],
    ]
):
    """Asynchronous client over an :class:`~cobra_ppm_client.transports.base.AsyncTransport`;
    the same methods as :class:`Client`, awaited."""

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the transport; safe to call twice."""
        await self.transport.aclose()

    async def ready(self, *, timeout: float = 5.0) -> bool:
        """True when the server is ready (REST ``/readyz`` 200, gRPC health SERVING); no retries."""
        return await self.transport.ready(timeout)

    async def _query(
        self,
        method: str,
        body: Dict[str, Any],
        parse: Parse,
        timeout: Optional[float],
        request_id: Optional[str],
    ) -> Any:
        async def attempt(remaining: Optional[float], rid: str) -> Any:
            return parse_result(parse, await self.transport.call(method, body, remaining, rid), rid)

        return await async_call_with_retries(
            attempt, timeout=self._deadline(timeout), retry=self.retry, request_id=request_id
        )
