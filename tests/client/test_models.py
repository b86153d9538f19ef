"""Typed requests and results: the REST shapes, and the conversion to protobuf and back."""

from __future__ import annotations

import math

import pytest

from cobra_ppm_client import (
    Block,
    InvalidArgument,
    NextBestActionRequest,
    NextBestActionResult,
    Noise,
    StabilityRequest,
    StabilityResult,
    Tower,
)
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1.convert import to_dict, to_message


def test_typed_helpers_build_the_rest_body_leaving_defaults_out() -> None:
    request = NextBestActionRequest(
        Tower([Block((0, 0, 0.0375)), Block((0.02, 0, 0.1125), orientation=(0, 0, 0, 1))]),
        block=Block(None, size=(0.075, 0.075, 0.05), mass=0.2),
        noise=Noise(observation_sigma=0.004, action_sigma=(0.01, 0.02, 0.001)),
        grid=(3, 3),
        seed=9,
    )
    assert request.to_dict() == {
        "tower": {
            "blocks": [
                {"position": [0.0, 0.0, 0.0375]},
                {"position": [0.02, 0.0, 0.1125], "orientation": [0.0, 0.0, 0.0, 1.0]},
            ]
        },
        "block": {"size": [0.075, 0.075, 0.05], "mass": 0.2},
        "noise": {"observation_sigma": 0.004, "action_sigma": [0.01, 0.02, 0.001]},
        "grid": [3, 3],
        "seed": 9,
    }


def test_from_dict_rejects_an_unknown_field_by_name() -> None:
    with pytest.raises(InvalidArgument) as caught:
        StabilityRequest.from_dict({"tower": {"blocks": []}, "sample": 5})
    assert caught.value.field == "sample"
    with pytest.raises(InvalidArgument) as caught:
        NextBestActionRequest.from_dict({"grid": [3, 3]})
    assert caught.value.field == "tower"


def test_stability_result_round_trips_the_wire_json() -> None:
    wire = {
        "p_stable": 0.625,
        "stable": True,
        "threshold": 0.5,
        "samples": 8,
        "ess": 8.0,
        "interval": [0.3, 0.86],
        "seed": 2**62,
        "elapsed_ms": 3.5,
    }
    result = StabilityResult.from_dict(wire)
    assert result.seed == 2**62
    assert result.to_dict() == wire


def test_proto_request_carries_every_field() -> None:
    body = StabilityRequest(
        {"blocks": [{"id": "a", "position": [0, 0, 0.0375], "mass": 0.2, "friction": 0.5}]},
        noise={"observation_sigma": 0.003, "action_mean": [0, 0.001, 0]},
        samples=8,
        seed=2**63 - 1,
        threshold=0.4,
        return_samples=True,
    ).to_dict()
    message = to_message(body, pb.StabilityRequest)
    block = message.tower.blocks[0]
    assert (block.id, list(block.position), block.mass, block.friction) == (
        "a",
        [0.0, 0.0, 0.0375],
        0.2,
        0.5,
    )
    assert block.HasField("friction")
    assert list(message.noise.observation_sigma) == [0.003]
    assert list(message.noise.action_mean) == [0.0, 0.001, 0.0]
    assert (message.samples, message.seed, message.threshold) == (8, 2**63 - 1, 0.4)
    assert message.return_samples is True
    assert message.HasField("noise")


def test_proto_conversion_names_bad_fields() -> None:
    with pytest.raises(InvalidArgument) as caught:
        to_message({"tower": {"blocks": [{"position": [0, 0, "z"]}]}}, pb.NextBestActionRequest)
    assert caught.value.field == "tower.blocks[0].position"
    with pytest.raises(InvalidArgument) as caught:
        to_message({"tower": {"blocks": []}, "seed": -1}, pb.NextBestActionRequest)
    assert caught.value.field == "seed"
    with pytest.raises(InvalidArgument) as caught:
        to_message({"tower": {"blocks": []}, "tau": 0.5}, pb.NextBestActionRequest)
    assert caught.value.field == "tau"


def test_proto_responses_become_the_same_typed_results() -> None:
    action = pb.Action(x=0.01, y=0.0, p_stable=0.9)
    message = pb.NextBestActionResponse(
        action=action,
        feasible=True,
        best=action,
        baseline=pb.Action(x=0.0, y=0.0, p_stable=0.8),
        candidates=[action],
        stable_set=[0],
        samples=8,
        seed=5,
        elapsed_ms=1.0,
    )
    result = NextBestActionResult.from_dict(to_dict(message))
    assert isinstance(result, NextBestActionResult)
    assert result.to_dict()["action"] == {"x": 0.01, "y": 0.0, "p_stable": 0.9}
    detail = pb.SampleDetail(positions=[0, 0, 0.0375, 0.01, 0, 0.1125], weight=0.5, stable=True)
    stability = StabilityResult.from_dict(
        to_dict(pb.StabilityResponse(p_stable=1.0, interval=[0.7, 1.0], samples_detail=[detail]))
    )
    assert stability.samples_detail is not None
    assert stability.samples_detail[0].positions == ((0, 0, 0.0375), (0.01, 0, 0.1125))
    assert math.isclose(stability.interval[0], 0.7)


def test_adaptive_request_and_answer_round_trip_on_both_transports() -> None:
    tower = Tower([Block((0, 0, 0.0375)), Block((0.01, 0, 0.1125))])
    body = NextBestActionRequest(tower, samples=50, seed=3, adaptive=True).to_dict()
    assert body["adaptive"] is True
    assert to_message(body, pb.NextBestActionRequest).adaptive is True
    assert "adaptive" not in NextBestActionRequest(tower).to_dict()
    answer = {
        "action": {"x": 0.01, "y": 0.0, "p_stable": 0.9},
        "feasible": True,
        "best": {"x": 0.01, "y": 0.0, "p_stable": 0.95, "samples": 30},
        "baseline": {"x": 0.01, "y": 0.0, "p_stable": 0.95},
        "candidates": [{"x": 0.01, "y": 0.0, "p_stable": 0.95, "samples": 30}],
        "stable_set": [0],
        "samples": 50,
        "seed": 3,
        "elapsed_ms": 12.5,
        "routes": {"screen": 10, "early_stop": 15, "full": 5},
        "chosen_by": "centroid",
        "confidence": 0.95,
    }
    result = NextBestActionResult.from_dict(answer)
    assert result.to_dict() == answer
    assert result.candidates[0].samples == 30 and result.confidence == 0.95
    message = to_message(answer, pb.NextBestActionResponse)
    assert NextBestActionResult.from_dict(to_dict(message)) == result
