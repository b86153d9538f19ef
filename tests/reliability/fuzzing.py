"""Fuzzers shared by the test suite (a few hundred cases) and ``benchmarks/fuzz.py`` (thousands).

* REST: schemathesis generates requests from the live ``/openapi.json``, valid and
  invalid (negative mode), for every operation.
* gRPC: hypothesis builds protobuf messages field by field (NaN, infinities, wrong
  lengths, huge integers, odd strings), mutates valid encodings byte by byte, and
  sends raw garbage.

A case fails when the server answers 5xx / INTERNAL / UNKNOWN, an error body that
is not the contract's shape, or a 200 whose numbers are out of range. Failures are
collected, not raised, so a run reports every kind it met.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import grpc
import httpx
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb

# a grpc status that is an answer, not a bug; anything else is a failure
GRPC_ANSWERS = {
    grpc.StatusCode.OK,
    grpc.StatusCode.INVALID_ARGUMENT,
    grpc.StatusCode.RESOURCE_EXHAUSTED,  # a message past max_body_bytes
}


@dataclass
class FuzzReport:
    transport: str
    cases: int = 0
    seconds: float = 0.0
    statuses: Counter[str] = field(default_factory=Counter)
    failures: list[str] = field(default_factory=list)

    def record(self, status: str, failure: str | None = None) -> None:
        self.cases += 1
        self.statuses[status] += 1
        if failure is not None and len(self.failures) < 50:
            self.failures.append(failure)

    def summary(self) -> str:
        rate = self.cases / self.seconds if self.seconds else 0.0
        statuses = ", ".join(f"{k}: {v}" for k, v in sorted(self.statuses.items()))
        return (
            f"{self.transport}: {self.cases} cases in {self.seconds:.1f} s ({rate:.0f}/s), "
            f"{len(self.failures)} failures; statuses {statuses}"
        )


def _hypothesis_settings(max_examples: int) -> settings:
    return settings(
        max_examples=max_examples,
        deadline=None,
        database=None,
        derandomize=False,
        phases=[Phase.generate],  # no shrinking: failures are collected, not raised
        suppress_health_check=list(HealthCheck),
    )


# -- REST ------------------------------------------------------------------------


def _check_rest(response: httpx.Response) -> str | None:
    status = response.status_code
    if status >= 500:
        return f"{status}: {response.text[:300]}"
    if status == 200 and "json" not in response.headers.get("content-type", ""):
        return None  # /metrics: Prometheus text
    try:
        body = response.json()
    except ValueError:
        return f"{status}: not JSON: {response.text[:200]}"
    if status >= 400:
        error = body.get("error") if isinstance(body, dict) else None
        if not isinstance(error, dict) or not {"code", "message"} <= set(error):
            return f"{status}: error body not in the contract's shape: {body!r:.200}"
        if status == 422 and "field" not in error:
            return f"422 without a field: {body!r:.200}"
    elif isinstance(body, dict) and "p_stable" in body:
        p = body["p_stable"]
        if not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
            return f"p_stable not a probability: {body!r:.300}"
    return None


def fuzz_rest(base_url: str, cases: int, *, headers: dict[str, str] | None = None) -> FuzzReport:
    """Up to ``cases`` schemathesis cases spread over every operation, both modes."""
    import schemathesis
    from schemathesis import GenerationMode

    report = FuzzReport("rest")
    schema = schemathesis.openapi.from_url(f"{base_url}/openapi.json", headers=headers or {})
    # an operation schemathesis cannot read would be an Err: .ok() raises, as it should
    operations = [result.ok() for result in schema.get_all_operations()]  # type: ignore[union-attr]
    posts = [op for op in operations if op.method.upper() == "POST"]
    gets = [op for op in operations if op.method.upper() != "POST"]
    plan: list[tuple[Any, GenerationMode, int]] = []
    for op in posts:  # the query endpoints get nearly all the cases
        plan.append((op, GenerationMode.POSITIVE, cases * 2 // (5 * len(posts))))
        plan.append((op, GenerationMode.NEGATIVE, cases * 3 // (5 * len(posts))))
    for op in gets:
        plan.append((op, GenerationMode.POSITIVE, max(1, cases // 200)))
    started = time.perf_counter()
    with httpx.Client(base_url=base_url, headers=headers, timeout=60) as client:
        for operation, mode, count in plan:
            if count > 0:
                _fuzz_operation(client, base_url, operation, mode, count, report)
    report.seconds = time.perf_counter() - started
    return report


def _fuzz_operation(
    client: httpx.Client, base_url: str, operation: Any, mode: Any, count: int, report: FuzzReport
) -> None:
    @_hypothesis_settings(count)
    @given(case=operation.as_strategy(generation_mode=mode))
    def run(case: Any) -> None:
        kwargs = case.as_transport_kwargs(base_url=base_url)
        content = _content(kwargs)
        if mode.value == "positive":
            content = _seated(content)
        try:
            response = client.request(
                kwargs["method"],
                kwargs["url"],
                headers={**dict(client.headers), **(kwargs.get("headers") or {})},
                params=kwargs.get("params"),
                content=content,
            )
        except httpx.HTTPError as exc:
            report.record("transport-error", f"{operation.label}: {exc!r}")
            return
        failure = _check_rest(response)
        label = f"{operation.label} [{mode.value}] {content!r:.400}"
        report.record(str(response.status_code), None if failure is None else f"{label}: {failure}")

    run()


def _seated(content: bytes | None) -> bytes | None:
    """A schema-valid body with its blocks seated as one column (SPEC §9: the schema cannot
    say that a block must rest on something, so a generated scene nearly always floats);
    the negative cases go as generated, so the geometric refusals are fuzzed there."""
    import json

    import numpy as np

    from cobra_ppm.core.geometry import vertical_half_extents

    if content is None:
        return content
    try:
        body = json.loads(content)
    except ValueError:
        return content
    if not isinstance(body, dict):
        return content
    looks = [body["tower"]] if isinstance(body.get("tower"), dict) else []
    if isinstance(body.get("observations"), list):
        looks += [look for look in body["observations"] if isinstance(look, dict)]
    for look in looks:
        blocks = [b for b in look.get("blocks") or [] if isinstance(b, dict)]
        if not blocks or not all(len(b.get("position") or []) == 3 for b in blocks):
            continue
        x, y, _ = blocks[0]["position"]
        z = 0.0
        for block in blocks:
            size = np.array([block.get("size") or [0.075] * 3], dtype=float)
            quaternion = np.array(block.get("orientation") or [0, 0, 0, 1], dtype=float)
            norm = float(np.linalg.norm(quaternion))
            if size.shape != (1, 3) or quaternion.shape != (4,) or not norm:
                break
            half = float(vertical_half_extents(size, (quaternion / norm)[None])[0])
            block["position"] = [x, y, z + half]
            z += 2 * half
    return json.dumps(body).encode()


def _content(kwargs: dict[str, Any]) -> bytes | None:
    """The body schemathesis serialised, as bytes (it may give json=, data= or content=)."""
    import json

    if kwargs.get("json") is not None:
        return json.dumps(kwargs["json"]).encode()
    data = kwargs.get("content", kwargs.get("data"))
    if data is None:
        return None
    return data if isinstance(data, bytes) else str(data).encode()


# -- gRPC ------------------------------------------------------------------------

_FLOATS = st.one_of(
    st.floats(-1.0, 1.0),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-9, 0.0375, 0.075, 1e308, -1e308]),
)
_VECTORS = st.lists(_FLOATS, max_size=5)
_INT64 = st.one_of(st.integers(-(2**63), 2**63 - 1), st.integers(-3, 8))
_UINT64 = st.one_of(st.integers(0, 2**64 - 1), st.integers(0, 10))


@st.composite
def _blocks(draw: st.DrawFn) -> pb.Block:
    kwargs: dict[str, Any] = {}
    position = draw(st.one_of(st.lists(st.floats(-0.05, 0.3), min_size=3, max_size=3), _VECTORS))
    kwargs["position"] = position
    if draw(st.booleans()):
        kwargs["orientation"] = draw(_VECTORS)
    if draw(st.booleans()):
        kwargs["size"] = draw(_VECTORS)
    if draw(st.booleans()):
        kwargs["mass"] = draw(_FLOATS)
    if draw(st.booleans()):
        kwargs["friction"] = draw(_FLOATS)
    if draw(st.booleans()):
        kwargs["id"] = draw(st.text(max_size=20))
    return pb.Block(**kwargs)


@st.composite
def _noise(draw: st.DrawFn) -> pb.Noise:
    return pb.Noise(
        observation_sigma=draw(_VECTORS),
        observation_mean=draw(_VECTORS),
        action_sigma=draw(_VECTORS),
        action_mean=draw(_VECTORS),
    )


@st.composite
def stability_requests(draw: st.DrawFn) -> pb.StabilityRequest:
    request = pb.StabilityRequest(tower=pb.Tower(blocks=draw(st.lists(_blocks(), max_size=4))))
    if draw(st.booleans()):
        request.noise.CopyFrom(draw(_noise()))
    if draw(st.booleans()):
        request.samples = draw(_INT64)
    if draw(st.booleans()):
        request.seed = draw(_UINT64)
    if draw(st.booleans()):
        request.threshold = draw(_FLOATS)
    if draw(st.booleans()):
        request.return_samples = draw(st.booleans())
    return request


@st.composite
def action_requests(draw: st.DrawFn) -> pb.NextBestActionRequest:
    request = pb.NextBestActionRequest(
        tower=pb.Tower(blocks=draw(st.lists(_blocks(), max_size=4))),
        grid=draw(
            st.one_of(st.lists(st.integers(-2, 5), max_size=3), st.lists(_INT64, max_size=3))
        ),
    )
    if draw(st.booleans()):
        request.block.CopyFrom(draw(_blocks()))
    if draw(st.booleans()):
        request.noise.CopyFrom(draw(_noise()))
    if draw(st.booleans()):
        request.samples = draw(_INT64)
    if draw(st.booleans()):
        request.seed = draw(_UINT64)
    for name in ("tau_stable", "tau_cluster"):
        if draw(st.booleans()):
            setattr(request, name, draw(_FLOATS))
    return request


@st.composite
def plausible_requests(draw: st.DrawFn) -> pb.StabilityRequest:
    """Mostly valid stability requests, so the computation itself is fuzzed too."""
    count = draw(st.integers(1, 3))
    blocks = [
        pb.Block(
            position=[
                draw(st.floats(-0.04, 0.04)),
                draw(st.floats(-0.04, 0.04)),
                0.0375 + 0.075 * i + draw(st.floats(-0.01, 0.01)),
            ],
            mass=draw(st.floats(0.01, 2.0)),
        )
        for i in range(count)
    ]
    request = pb.StabilityRequest(
        tower=pb.Tower(blocks=blocks),
        samples=draw(st.integers(1, 4)),
        seed=draw(st.integers(0, 2**63 - 1)),
        threshold=draw(st.floats(0.0, 1.0)),
        return_samples=draw(st.booleans()),
    )
    if draw(st.booleans()):
        request.noise.observation_sigma.append(draw(st.floats(1e-6, 0.5)))
    return request


@st.composite
def _mutated(draw: st.DrawFn, messages: st.SearchStrategy[Any]) -> bytes:
    """A valid encoding with bytes flipped, cut, or spliced in."""
    data = bytearray(draw(messages).SerializeToString())
    for _ in range(draw(st.integers(1, 4))):
        action = draw(st.sampled_from(["flip", "cut", "insert"]))
        at = draw(st.integers(0, len(data)))
        if action == "flip" and data:
            data[min(at, len(data) - 1)] ^= draw(st.integers(1, 255))
        elif action == "cut":
            del data[at:]
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
    return bytes(data)


def _wire_cases() -> st.SearchStrategy[tuple[str, bytes]]:
    methods = {
        "PredictStability": stability_requests(),
        "SelectNextBestAction": action_requests(),
    }
    structured = [
        st.tuples(st.just(name), strategy.map(lambda m: m.SerializeToString()))
        for name, strategy in methods.items()
    ]
    mutated = [st.tuples(st.just(name), _mutated(s)) for name, s in methods.items()]
    plausible = st.tuples(
        st.just("PredictStability"), plausible_requests().map(lambda m: m.SerializeToString())
    )
    garbage = st.tuples(st.sampled_from([*methods, "GetInfo"]), st.binary(max_size=256))
    return st.one_of(*structured, plausible, *mutated, garbage)


def _check_grpc_reply(method: str, reply: bytes) -> str | None:
    if method == "PredictStability":
        message = pb.StabilityResponse.FromString(reply)
        if not 0.0 <= message.p_stable <= 1.0 or not math.isfinite(message.ess):
            return f"out-of-range answer {message}"
    elif method == "SelectNextBestAction":
        message = pb.NextBestActionResponse.FromString(reply)
        if not message.candidates:
            return "no candidates in an OK answer"
    return None


def fuzz_grpc(
    target: str,
    cases: int,
    *,
    metadata: tuple[tuple[str, str], ...] = (),
    credentials: grpc.ChannelCredentials | None = None,
) -> FuzzReport:
    """``cases`` hypothesis-made messages, mutations and garbage, sent as raw bytes."""
    report = FuzzReport("grpc")
    channel = (
        grpc.secure_channel(target, credentials) if credentials else grpc.insecure_channel(target)
    )
    calls = {
        name: channel.unary_unary(f"/cobra_ppm.v1.CobraPPM/{name}")
        for name in ("PredictStability", "SelectNextBestAction", "GetInfo")
    }
    started = time.perf_counter()

    @_hypothesis_settings(cases)
    @given(case=_wire_cases())
    def run(case: tuple[str, bytes]) -> None:
        method, data = case
        try:
            reply = calls[method](data, timeout=60, metadata=metadata)
        except grpc.RpcError as exc:
            code = exc.code()
            failure = None if code in GRPC_ANSWERS else f"{method}: {code.name} {exc.details()}"
            report.record(code.name, failure)
            return
        report.record("OK", _check_grpc_reply(method, reply))

    try:
        run()
    finally:
        channel.close()
    report.seconds = time.perf_counter() - started
    return report
