"""A real server on loopback: REST and gRPC agree with the Python API, health, metrics, errors."""

from __future__ import annotations

import grpc
import httpx
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from prometheus_client.parser import text_string_to_metric_families

from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1 import cobra_ppm_pb2_grpc as pb_grpc
from cobra_ppm_client.v1.convert import to_dict, to_message

TOWER = {
    "blocks": [
        {"position": [0.0, 0.0, 0.0375]},
        {"position": [0.02, 0.005, 0.1125], "mass": 0.12},
        {"position": [0.036, 0.0, 0.1875]},
    ]
}
STABILITY = {"tower": TOWER, "samples": 24, "seed": 4242, "threshold": 0.4}
ACTION = {"tower": {"blocks": TOWER["blocks"][:2]}, "samples": 10, "seed": 77, "grid": [3, 3]}


def numbers(answer: dict) -> dict:
    return {k: v for k, v in answer.items() if k != "elapsed_ms"}


def grpc_stability(request: dict) -> pb.StabilityRequest:
    return to_message(request, pb.StabilityRequest)


def grpc_action(request: dict) -> pb.NextBestActionRequest:
    return to_message(request, pb.NextBestActionRequest)


@pytest.fixture(scope="module")
def python_answers():
    with Reasoner() as reasoner:
        s = reasoner.stability(TOWER, samples=24, seed=4242, threshold=0.4).to_dict()
        a = reasoner.next_best_action(ACTION["tower"], samples=10, seed=77, grid=(3, 3)).to_dict()
    return numbers(s), numbers(a)


@pytest.fixture(scope="module")
def stub(live_server):
    with grpc.insecure_channel(live_server.grpc_target) as channel:
        yield pb_grpc.CobraPPMStub(channel), channel


def test_rest_grpc_and_python_api_give_identical_numbers(live_server, stub, python_answers):
    py_s, py_a = python_answers
    rest_s = httpx.post(f"{live_server.http_url}/v1/stability", json=STABILITY, timeout=60).json()
    rest_a = httpx.post(
        f"{live_server.http_url}/v1/next-best-action", json=ACTION, timeout=60
    ).json()
    grpc_s = to_dict(stub[0].PredictStability(grpc_stability(STABILITY), timeout=60))
    grpc_a = to_dict(stub[0].SelectNextBestAction(grpc_action(ACTION), timeout=60))
    assert 0.0 < py_s["p_stable"] < 1.0  # borderline: a disagreement would show
    assert numbers(rest_s) == py_s == numbers(grpc_s)
    assert numbers(rest_a) == py_a == numbers(grpc_a)


def test_adaptive_answers_agree_on_every_transport_and_spend_fewer_samples(live_server, stub):
    # default cubes: inside the fast path's envelope, so the query is quick under load
    tower = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.02, 0.005, 0.1125]}]}
    body = {"tower": tower, "samples": 30, "seed": 2718, "grid": [5, 5], "adaptive": True}
    with Reasoner() as reasoner:
        py = reasoner.next_best_action(
            tower, samples=30, seed=2718, grid=(5, 5), adaptive=True
        ).to_dict()
    rest = httpx.post(f"{live_server.http_url}/v1/next-best-action", json=body, timeout=60).json()
    over_grpc = to_dict(stub[0].SelectNextBestAction(grpc_action(body), timeout=60))
    assert numbers(rest) == numbers(py) == numbers(over_grpc)  # split over 2 workers, by batch
    assert rest["confidence"] == 0.95
    counts = [c["samples"] for c in rest["candidates"]]
    assert max(counts) <= 30 and min(counts) < 30
    skipped = [c["unsimulated"] for c in rest["candidates"]]
    assert all(0 <= u <= k for u, k in zip(skipped, counts, strict=True))
    fixed = httpx.post(
        f"{live_server.http_url}/v1/next-best-action", json={**body, "adaptive": False}, timeout=60
    ).json()
    assert "confidence" not in fixed
    assert not any("unsimulated" in c for c in fixed["candidates"])
    assert {c["samples"] for c in fixed["candidates"]} == {30}


def test_adaptive_must_be_a_boolean_on_rest(live_server):
    body = {**ACTION, "adaptive": "yes"}
    response = httpx.post(f"{live_server.http_url}/v1/next-best-action", json=body, timeout=60)
    assert response.status_code == 422
    assert response.json()["error"]["field"] == "adaptive"


def test_two_workers_give_the_single_process_answer(live_server, python_answers):
    info = httpx.get(f"{live_server.http_url}/v1/info", timeout=10).json()
    assert info["pool"]["workers"] == 2  # so the query above was split over two processes
    # a fresh query, compared with a one-worker computation in this process
    body = {**ACTION, "seed": 31337, "grid": [4, 4]}
    split = httpx.post(f"{live_server.http_url}/v1/next-best-action", json=body, timeout=60)
    with Reasoner() as reasoner:
        single = reasoner.next_best_action(body["tower"], samples=10, seed=31337, grid=(4, 4))
    assert numbers(split.json()) == numbers(single.to_dict())


def test_grpc_health_says_serving_and_reflection_lists_the_service(live_server, stub):
    health = health_pb2_grpc.HealthStub(stub[1])
    for service in ("", "cobra_ppm.v1.CobraPPM"):
        answer = health.Check(health_pb2.HealthCheckRequest(service=service), timeout=5)
        assert answer.status == health_pb2.HealthCheckResponse.SERVING
    from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

    reflect = reflection_pb2_grpc.ServerReflectionStub(stub[1])
    replies = reflect.ServerReflectionInfo(
        iter([reflection_pb2.ServerReflectionRequest(list_services="")]), timeout=5
    )
    names = {s.name for r in replies for s in r.list_services_response.service}
    assert "cobra_ppm.v1.CobraPPM" in names and "grpc.health.v1.Health" in names


def _count(text: str, transport: str, method: str) -> float:
    for family in text_string_to_metric_families(text):
        if family.name == "cobra_requests":
            return sum(
                s.value
                for s in family.samples
                if s.name == "cobra_requests_total"
                and s.labels["transport"] == transport
                and s.labels["method"] == method
                and s.labels["status"] == "ok"
            )
    return 0.0


def test_metrics_count_a_request_on_each_transport(live_server, stub):
    url = f"{live_server.http_url}/metrics"
    before = httpx.get(url).text
    small = {"tower": {"blocks": TOWER["blocks"][:1]}, "samples": 2, "seed": 1, "threshold": 0.5}
    httpx.post(f"{live_server.http_url}/v1/stability", json=small, timeout=30).raise_for_status()
    stub[0].PredictStability(grpc_stability(small), timeout=30)
    after = httpx.get(url).text
    assert _count(after, "rest", "stability") == _count(before, "rest", "stability") + 1
    assert _count(after, "grpc", "stability") == _count(before, "grpc", "stability") + 1
    names = {f.name for f in text_string_to_metric_families(after)}
    assert {
        "cobra_request_duration_seconds",
        "cobra_queue_wait_seconds",
        "cobra_compute_seconds",
        "cobra_rollouts",
        "cobra_workers_busy",
        "cobra_workers",
        "cobra_workers_alive",
        "cobra_build_info",
        "process_cpu_seconds",
        "cobra_inflight_requests",
        "cobra_worker_restarts",
    } <= names


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"tower": {"blocks": [{"position": [0, 0, 0.0375], "mass": -1}]}}, "tower.blocks[0].mass"),
        ({"tower": {"blocks": [{"position": [0, 0, 0.0375]}]}, "samples": 0}, "samples"),
        ({"tower": {"blocks": [{"position": [0, 0]}]}}, "tower.blocks[0].position"),
        ({"tower": {"blocks": [{"position": [0, 0, 0.0375]}]}, "colour": "red"}, "colour"),
        ({"tower": {"blocks": []}}, "tower.blocks"),
    ],
)
def test_invalid_input_is_422_naming_the_field(live_server, body, field):
    response = httpx.post(f"{live_server.http_url}/v1/stability", json=body, timeout=30)
    assert response.status_code == 422
    error = response.json()["error"]
    assert error["code"] == "invalid_argument"
    assert error["field"] == field
    assert field in error["message"]


def test_invalid_input_is_invalid_argument_naming_the_field_on_grpc(live_server, stub):
    bad = pb.StabilityRequest(tower=pb.Tower(blocks=[pb.Block(position=[0, 0, 0.0375], mass=-1.0)]))
    with pytest.raises(grpc.RpcError) as caught:
        stub[0].PredictStability(bad, timeout=30)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "tower.blocks[0].mass" in caught.value.details()
    trailing = dict(caught.value.trailing_metadata())
    assert trailing["cobra-field"] == "tower.blocks[0].mass"


def test_garbage_bytes_on_grpc_are_invalid_argument(live_server, stub):
    call = stub[1].unary_unary(
        "/cobra_ppm.v1.CobraPPM/PredictStability",
        request_serializer=None,
        response_deserializer=None,
    )
    with pytest.raises(grpc.RpcError) as caught:
        call(b"\xff\xff\xff\x07garbage", timeout=10)
    assert caught.value.code() == grpc.StatusCode.INVALID_ARGUMENT


def test_request_id_is_echoed(live_server):
    response = httpx.get(f"{live_server.http_url}/v1/info", headers={"x-request-id": "robot-7"})
    assert response.headers["x-request-id"] == "robot-7"


def test_proto_to_body_mapping_keeps_isotropic_and_per_axis_sigma():
    req = pb.StabilityRequest(
        tower=pb.Tower(blocks=[pb.Block(position=[0, 0, 1])]),
        noise=pb.Noise(observation_sigma=[0.01], action_sigma=[0.01, 0.02, 0.03]),
    )
    body = to_dict(req, request=True)
    assert body["noise"] == {"observation_sigma": 0.01, "action_sigma": [0.01, 0.02, 0.03]}
    assert "samples" not in body
    act = to_dict(pb.NextBestActionRequest(tower=req.tower, grid=[3, 4]), request=True)
    assert act["grid"] == [3, 4] and "block" not in act
