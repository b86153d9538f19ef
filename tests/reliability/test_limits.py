"""Input limits: reported by /v1/info, enforced alike on REST (422) and gRPC (INVALID_ARGUMENT)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import grpc
import httpx
import pytest

from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1 import cobra_ppm_pb2_grpc as pb_grpc
from tests.conftest import LiveServer
from tests.reliability.conftest import ONE_BLOCK, info

JSON = {"content-type": "application/json"}
TINY_MASS = 5e-324  # the smallest double above zero: its ratio to any support is inf
MASS_FLOOR = "must be between 0.001 and 100.0 kg"


@pytest.fixture(scope="module")
def stub(tiny_server: LiveServer) -> Iterator[pb_grpc.CobraPPMStub]:
    with grpc.insecure_channel(tiny_server.grpc_target) as channel:
        yield pb_grpc.CobraPPMStub(channel)


def block(**fields: Any) -> dict[str, Any]:
    return {"position": [0.0, 0.0, 0.0375], **fields}


def test_info_reports_the_configured_limits(tiny_server: LiveServer) -> None:
    limits = info(tiny_server)["limits"]
    assert limits["max_blocks"] == 3
    assert limits["max_samples"] == 4
    assert limits["max_grid"] == 3
    assert limits["max_body_bytes"] == 1_000_000
    assert limits["max_timeout_s"] == 120.0
    assert limits["min_block_size"] == 0.005 and limits["max_mass"] == 100.0
    assert limits["min_mass"] == 0.001
    assert limits["max_observations"] == 32 and limits["max_seed"] == 2**63 - 1
    assert limits["min_quaternion_component"] == 1e-6


def test_the_look_and_seed_limits_info_states_are_the_ones_enforced(
    tiny_server: LiveServer,
) -> None:
    limits = info(tiny_server)["limits"]

    def post(**fields: Any) -> httpx.Response:
        body = {"samples": 1, **fields}
        return httpx.post(f"{tiny_server.http_url}/v1/stability", json=body, timeout=30)

    most = limits["max_observations"]
    assert post(observations=[ONE_BLOCK] * most, seed=limits["max_seed"]).status_code == 200
    too_many = post(observations=[ONE_BLOCK] * (most + 1)).json()["error"]
    assert too_many["field"] == "observations" and f"1 to {most} towers" in too_many["message"]
    assert post(tower=ONE_BLOCK, seed=limits["max_seed"] + 1).json()["error"]["field"] == "seed"


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("stability", {"tower": ONE_BLOCK, "samples": 5}, "samples"),
        ("stability", {"tower": ONE_BLOCK, "samples": True}, "samples"),
        ("stability", {"tower": ONE_BLOCK, "samples": "3"}, "samples"),
        ("stability", {"tower": ONE_BLOCK, "samples": 2.5}, "samples"),
        ("stability", {"tower": ONE_BLOCK, "seed": 2**63}, "seed"),
        ("stability", {"tower": ONE_BLOCK, "seed": -1}, "seed"),
        ("stability", {"tower": ONE_BLOCK, "threshold": 1.5}, "threshold"),
        ("stability", {"tower": ONE_BLOCK, "return_samples": 1}, "return_samples"),
        ("stability", {"tower": {"blocks": [block()] * 4}}, "tower.blocks"),
        (
            "stability",
            {"tower": {"blocks": [block(size=[0.1, 0, 0.1])]}},
            "tower.blocks[0].size[1]",
        ),
        ("stability", {"tower": {"blocks": [block(friction=-0.1)]}}, "tower.blocks[0].friction"),
        ("stability", {"tower": {"blocks": [block(mass=1e9)]}}, "tower.blocks[0].mass"),
        (
            "stability",
            {"tower": {"blocks": [block(position=[1e6, 0, 0])]}},
            "tower.blocks[0].position[0]",
        ),
        (
            "stability",
            {"tower": {"blocks": [block(orientation=[0, 0, 0, 0])]}},
            "tower.blocks[0].orientation",
        ),
        (
            "stability",
            {"tower": {"blocks": [block(orientation=[0, 0, 1])]}},
            "tower.blocks[0].orientation",
        ),
        ("stability", {"tower": {"blocks": [block(colour="red")]}}, "tower.blocks[0].colour"),
        (
            "stability",
            {"tower": ONE_BLOCK, "noise": {"observation_sigma": 0}},
            "noise.observation_sigma",
        ),
        (
            "stability",
            {"tower": ONE_BLOCK, "noise": {"action_sigma": [0.01, -1, 0.01]}},
            "noise.action_sigma[1]",
        ),
        (
            "stability",
            {"tower": ONE_BLOCK, "noise": {"observation_mean": [0, 0, 9]}},
            "noise.observation_mean[2]",
        ),
        ("next-best-action", {"tower": ONE_BLOCK, "grid": [4, 1]}, "grid[0]"),
        ("next-best-action", {"tower": ONE_BLOCK, "grid": [2, 0]}, "grid[1]"),
        ("next-best-action", {"tower": ONE_BLOCK, "grid": [2]}, "grid"),
        ("next-best-action", {"tower": ONE_BLOCK, "tau_stable": -0.5}, "tau_stable"),
        ("next-best-action", {"tower": {"blocks": [block()] * 3}}, "tower.blocks"),
        ("next-best-action", {"tower": ONE_BLOCK, "block": {"mass": 0}}, "block.mass"),
        ("stability", {"tower": {"blocks": [block(mass=TINY_MASS)]}}, "tower.blocks[0].mass"),
        ("next-best-action", {"tower": ONE_BLOCK, "block": {"mass": TINY_MASS}}, "block.mass"),
        ("next-best-action", {"tower": ONE_BLOCK, "block": {"mass": 0.0009}}, "block.mass"),
    ],
)
def test_a_violation_is_422_naming_the_field(
    tiny_server: LiveServer, path: str, body: dict[str, Any], field: str
) -> None:
    response = httpx.post(f"{tiny_server.http_url}/v1/{path}", json=body, timeout=30)
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert (error["code"], error["field"]) == ("invalid_argument", field)
    assert error["message"].startswith(f"{field}: ")


@pytest.mark.parametrize(
    ("raw", "field", "words"),
    [
        (
            b'{"tower": {"blocks": [{"position": [NaN, 0, 0.0375]}]}}',
            "tower.blocks[0].position[0]",
            "finite",
        ),
        (
            b'{"tower": {"blocks": [{"position": [0, 0, 0.0375]}]}, "threshold": Infinity}',
            "threshold",
            "finite",
        ),
        (
            b'{"tower": {"blocks": [{"position": [0, 0, 0.0375]}]}, "threshold": -Infinity}',
            "threshold",
            "finite",
        ),
        (b'{"tower": ', "body", "not valid JSON"),
        (b"[" * 50_000, "body", "could not be parsed"),
        (b"[1, 2]", "body", "valid dictionary"),
        (b"", "body", ""),
    ],
)
def test_non_finite_numbers_and_broken_json_are_422(
    tiny_server: LiveServer, raw: bytes, field: str, words: str
) -> None:
    response = httpx.post(f"{tiny_server.http_url}/v1/stability", content=raw, headers=JSON)
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["field"] == field
    assert words in error["message"]


def test_a_declared_oversize_body_is_413_before_it_is_read(tiny_server: LiveServer) -> None:
    response = httpx.post(
        f"{tiny_server.http_url}/v1/stability", content=b" " * 1_000_001, headers=JSON
    )
    assert response.status_code == 413
    assert response.json()["error"] == {
        "code": "payload_too_large",
        "message": "request body exceeds 1000000 bytes",
    }


def test_a_chunked_oversize_body_is_413(tiny_server: LiveServer) -> None:
    def chunks() -> Iterator[bytes]:
        for _ in range(300):  # 1.2 MB, no content-length
            yield b" " * 4000

    response = httpx.post(f"{tiny_server.http_url}/v1/stability", content=chunks(), headers=JSON)
    assert response.status_code == 413
    assert response.json()["error"]["code"] == "payload_too_large"


def test_a_chunked_body_under_the_limit_is_answered(tiny_server: LiveServer) -> None:
    payload = httpx.Request("POST", "/", json={"tower": ONE_BLOCK, "samples": 2, "seed": 3}).content

    def chunks() -> Iterator[bytes]:
        for i in range(0, len(payload), 7):
            yield payload[i : i + 7]

    response = httpx.post(f"{tiny_server.http_url}/v1/stability", content=chunks(), headers=JSON)
    assert response.status_code == 200, response.text
    assert response.json()["samples"] == 2


def test_an_oversize_grpc_message_is_resource_exhausted(tiny_server: LiveServer) -> None:
    with grpc.insecure_channel(tiny_server.grpc_target) as channel:
        call = channel.unary_unary("/cobra_ppm.v1.CobraPPM/PredictStability")
        with pytest.raises(grpc.RpcError) as caught:
            call(b"\x0a" + b"\xff" * 1_100_000, timeout=10)
    assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED


def _grpc_error(
    stub: pb_grpc.CobraPPMStub, request: Any, method: str = "PredictStability"
) -> grpc.RpcError:
    with pytest.raises(grpc.RpcError) as caught:
        getattr(stub, method)(request, timeout=30)
    return caught.value


def _tower(**fields: Any) -> pb.Tower:
    return pb.Tower(blocks=[pb.Block(**{"position": [0.0, 0.0, 0.0375], **fields})])


@pytest.mark.parametrize(
    ("request_message", "field"),
    [
        (pb.StabilityRequest(tower=_tower(), samples=5), "samples"),
        (pb.StabilityRequest(tower=_tower(), seed=2**63), "seed"),
        (pb.StabilityRequest(tower=_tower(), threshold=float("nan")), "threshold"),
        (
            pb.StabilityRequest(tower=_tower(position=[0.0, float("inf"), 0.1])),
            "tower.blocks[0].position[1]",
        ),
        (pb.StabilityRequest(tower=_tower(position=[0.0, 0.0])), "tower.blocks[0].position"),
        (
            pb.StabilityRequest(tower=_tower(orientation=[0.0, 0.0, 0.0, 0.0])),
            "tower.blocks[0].orientation",
        ),
        (pb.StabilityRequest(tower=pb.Tower()), "tower.blocks"),
        (
            pb.StabilityRequest(tower=_tower(), noise=pb.Noise(observation_sigma=[0.1, 0.1])),
            "noise.observation_sigma",
        ),
    ],
)
def test_a_violation_is_invalid_argument_naming_the_field_on_grpc(
    stub: pb_grpc.CobraPPMStub, request_message: Any, field: str
) -> None:
    error = _grpc_error(stub, request_message)
    assert error.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert error.details().startswith(f"{field}: ")
    trailing = dict(error.trailing_metadata())
    assert trailing["cobra-code"] == "invalid_argument"
    assert trailing["cobra-field"] == field


def test_a_mass_below_the_floor_is_refused_stating_the_floor_and_the_floor_is_answered(
    tiny_server: LiveServer,
) -> None:
    def post(body: dict[str, Any]) -> httpx.Response:
        return httpx.post(f"{tiny_server.http_url}/v1/stability", json=body, timeout=30)

    two = {"blocks": [block(), block(position=[0, 0, 0.1125], mass=TINY_MASS)]}
    refused = post({"tower": two})
    assert refused.status_code == 422, refused.text
    assert refused.json()["error"]["message"] == f"tower.blocks[1].mass: {MASS_FLOOR}"
    answered = post({"tower": {"blocks": [block(mass=0.001)]}, "samples": 2, "seed": 1})
    assert answered.status_code == 200, answered.text


@pytest.mark.parametrize(
    ("request_message", "method", "field"),
    [
        (
            pb.StabilityRequest(tower=_tower(mass=TINY_MASS)),
            "PredictStability",
            "tower.blocks[0].mass",
        ),
        (
            pb.NextBestActionRequest(tower=_tower(), block=pb.Block(mass=TINY_MASS)),
            "SelectNextBestAction",
            "block.mass",
        ),
    ],
)
def test_a_mass_below_the_floor_is_invalid_argument_stating_the_floor_on_grpc(
    stub: pb_grpc.CobraPPMStub, request_message: Any, method: str, field: str
) -> None:
    error = _grpc_error(stub, request_message, method)
    assert error.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert error.details() == f"{field}: {MASS_FLOOR}"
    assert dict(error.trailing_metadata())["cobra-field"] == field


def test_the_openapi_document_states_the_mass_floor(tiny_server: LiveServer) -> None:
    schemas = httpx.get(f"{tiny_server.http_url}/openapi.json").json()["components"]["schemas"]
    for model in ("BlockModel", "PlacedBlockModel"):
        mass = schemas[model]["properties"]["mass"]
        (number,) = [b for b in mass.get("anyOf", [mass]) if b.get("type") == "number"]
        assert (number["minimum"], number["maximum"]) == (0.001, 100.0)
        assert "exclusiveMinimum" not in number


def test_grid_past_the_limit_is_invalid_argument_on_grpc(stub: pb_grpc.CobraPPMStub) -> None:
    error = _grpc_error(
        stub, pb.NextBestActionRequest(tower=_tower(), grid=[2, 9]), "SelectNextBestAction"
    )
    assert error.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert dict(error.trailing_metadata())["cobra-field"] == "grid[1]"


def test_a_quaternion_is_normalised_so_a_scaled_one_gives_the_same_answer(
    tiny_server: LiveServer,
) -> None:
    def ask(orientation: list[float]) -> dict[str, Any]:
        body = {"tower": {"blocks": [block(orientation=orientation)]}, "samples": 4, "seed": 11}
        response = httpx.post(f"{tiny_server.http_url}/v1/stability", json=body, timeout=30)
        assert response.status_code == 200, response.text
        return {k: v for k, v in response.json().items() if k != "elapsed_ms"}

    assert ask([0.0, 0.0, 0.0, 2.0]) == ask([0.0, 0.0, 0.0, 1.0])
    tilted = ask([0.0, 0.0, 0.3826834, 0.9238795])
    assert ask([0.0, 0.0, 3.826834, 9.238795]) == tilted
