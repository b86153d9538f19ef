"""The one proto<->dict conversion: REST shapes both ways, strict types naming the field,
and new fields (maps, lists of messages, optionals) converted with no new code."""

from __future__ import annotations

from typing import Any

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from cobra_ppm_client import InvalidArgument
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1.convert import RPCS, to_dict, to_message

STABILITY_ANSWER = {
    "p_stable": 0.75,
    "stable": True,
    "threshold": 0.5,
    "samples": 2,
    "ess": 2.0,
    "interval": [0.4, 0.9],
    "seed": 2**63 - 1,
    "elapsed_ms": 3.25,
    "samples_detail": [
        {"positions": [[0.0, 0.0, 0.0375], [0.01, 0.0, 0.1125]], "weight": 0.5, "stable": True},
        {"positions": [[0.0, 0.001, 0.0375], [0.02, 0.0, 0.1125]], "weight": 0.5, "stable": False},
    ],
}
ACTION = {"x": 0.01, "y": -0.02, "p_stable": 0.5}
ACTION_ANSWER = {
    "action": ACTION,
    "feasible": False,
    "best": ACTION,
    "baseline": ACTION,
    "candidates": [ACTION, ACTION],
    "stable_set": [],
    "samples": 10,
    "seed": 0,
    "elapsed_ms": 0.0,
    "routes": {"screen": 12, "early_stop": 0, "full": 3},
    "chosen_by": "best",
}


def test_answers_round_trip_in_the_rest_shape() -> None:
    stability = to_message(STABILITY_ANSWER, pb.StabilityResponse)
    assert list(stability.samples_detail[0].positions) == [0.0, 0.0, 0.0375, 0.01, 0.0, 0.1125]
    assert to_dict(stability) == STABILITY_ANSWER
    action = to_message(ACTION_ANSWER, pb.NextBestActionResponse)
    assert to_dict(action) == ACTION_ANSWER  # empty stable_set kept, zero seed kept


def test_an_answer_without_sample_detail_leaves_the_field_out() -> None:
    answer = {k: v for k, v in STABILITY_ANSWER.items() if k != "samples_detail"}
    assert to_dict(to_message(answer, pb.StabilityResponse)) == answer


def test_a_request_keeps_only_what_was_given() -> None:
    body = {
        "tower": {"blocks": [{"position": [0, 0, 0.0375], "mass": 0.2}, {"position": [0, 0, 1]}]},
        "block": {},
        "noise": {"observation_sigma": 0.004, "action_sigma": [0.01, 0.02, 0.001]},
        "grid": [3, 4],
        "seed": 0,
    }
    message = to_message(body, pb.NextBestActionRequest)
    assert message.HasField("block") and message.HasField("seed")
    assert to_dict(message, request=True) == {
        "tower": {"blocks": [{"position": [0.0, 0.0, 0.0375], "mass": 0.2},
                             {"position": [0.0, 0.0, 1.0]}]},
        "block": {},
        "noise": {"observation_sigma": 0.004, "action_sigma": [0.01, 0.02, 0.001]},
        "grid": [3, 4],
        "seed": 0,
    }  # fmt: skip
    assert to_dict(pb.StabilityRequest(), request=True) == {}


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"tower": {"blocks": [{"position": [0, 0, True]}]}}, "tower.blocks[0].position", "number"),
        ({"tower": {"blocks": [{"mass": "heavy"}]}}, "tower.blocks[0].mass", "number"),
        ({"tower": {"blocks": []}, "samples": 2.5}, "samples", "integer"),
        ({"tower": {"blocks": []}, "samples": True}, "samples", "integer"),
        ({"tower": {"blocks": []}, "return_samples": 1}, "return_samples", "boolean"),
        ({"tower": {"blocks": []}, "seed": -1}, "seed", ""),
        ({"tower": {"blocks": {}}}, "tower.blocks", "list"),
        ({"tower": []}, "tower", "object"),
        (
            {"tower": {"blocks": [{"position": [0, 0, 1]}], "frame": "map"}},
            "tower.frame",
            "unknown",
        ),
        ({"tower": {"blocks": []}, "grid": 3}, "grid", "list"),
    ],
)
def test_a_bad_value_names_its_field(body: dict[str, Any], field: str, words: str) -> None:
    with pytest.raises(InvalidArgument) as caught:
        to_message(body, pb.StabilityRequest if "grid" not in body else pb.NextBestActionRequest)
    assert caught.value.field == field
    assert words in caught.value.message


def test_the_rpc_table_names_every_method_of_the_service() -> None:
    service = pb.DESCRIPTOR.services_by_name["CobraPPM"]
    assert {m.name for m in service.methods} == {rpc.name for rpc in RPCS.values()}
    for rpc in RPCS.values():
        method = service.methods_by_name[rpc.name]
        assert method.input_type is rpc.request.DESCRIPTOR
        assert method.output_type is rpc.response.DESCRIPTOR


def _new_wave_message() -> Any:
    """A message with the shapes new wire fields take (a map, a list of messages, an
    optional number, a plain string), built at run time: nothing in convert knows it."""
    F = descriptor_pb2.FieldDescriptorProto
    file = descriptor_pb2.FileDescriptorProto(name="wave.proto", package="wave", syntax="proto3")
    prior = file.message_type.add(name="Prior")
    prior.field.add(name="block", number=1, type=F.TYPE_INT64, label=F.LABEL_OPTIONAL)
    prior.field.add(name="mean", number=2, type=F.TYPE_DOUBLE, label=F.LABEL_REPEATED)
    answer = file.message_type.add(name="Answer")
    entry = answer.nested_type.add(name="RoutesEntry")
    entry.options.map_entry = True
    entry.field.add(name="key", number=1, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    entry.field.add(name="value", number=2, type=F.TYPE_INT64, label=F.LABEL_OPTIONAL)
    answer.field.add(
        name="routes", number=1, type=F.TYPE_MESSAGE, label=F.LABEL_REPEATED,
        type_name=".wave.Answer.RoutesEntry",
    )  # fmt: skip
    answer.field.add(
        name="prior", number=2, type=F.TYPE_MESSAGE, label=F.LABEL_REPEATED,
        type_name=".wave.Prior",
    )  # fmt: skip
    answer.oneof_decl.add(name="_confidence")
    answer.field.add(
        name="confidence", number=3, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL,
        oneof_index=0, proto3_optional=True,
    )  # fmt: skip
    answer.field.add(name="mode", number=4, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName("wave.Answer"))


def test_new_fields_convert_without_new_code() -> None:
    answer_type = _new_wave_message()
    data = {
        "routes": {"screen": 40, "early_stop": 7, "full": 3},
        "prior": [{"block": 0, "mean": [0.0, 0.0, 0.0375]}],
        "confidence": 0.0,
        "mode": "fast",
    }
    message = to_message(data, answer_type)
    assert message.HasField("confidence")
    assert to_dict(message) == data
    assert to_dict(answer_type(), request=True) == {}  # nothing given, nothing sent
    assert to_dict(answer_type()) == {"routes": {}, "prior": [], "mode": ""}
    with pytest.raises(InvalidArgument) as caught:
        to_message({"routes": {"screen": "many"}}, answer_type)
    assert caught.value.field == "routes.screen"
    with pytest.raises(InvalidArgument) as caught:
        to_message({"prior": [{"block": 0, "sigma": 0.1}]}, answer_type)
    assert caught.value.field == "prior[0].sigma"
