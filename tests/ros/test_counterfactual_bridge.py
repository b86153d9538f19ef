"""The bridge's ``~counterfactual`` service against a real ROS master and a real server:
it answers as REST does, in the request's frame, and bad evidence comes back as the
server's error naming the field."""

from __future__ import annotations

from typing import Any

from tests.conftest import LiveServer
from tests.ros.harness import RosWorld
from tests.ros.test_ros_bridge import (  # noqa: F401 (the module's fixtures, used by name)
    CAMERA_TRANSLATION,
    HALF_TURN,
    TOWER,
    rest,
    server,
    world,
)

REQUEST = {"tower": TOWER, "action": [0.04, 0.0, 0.2], "stood": False, "samples": 20, "seed": 4}
REST_BODY = {
    "tower": TOWER,
    "action": {"x": 0.04, "y": 0.0},
    "outcome": {"stood": False},
    "samples": 20,
    "seed": 4,
}


def test_the_counterfactual_service_answers_as_rest_does(
    world: RosWorld,  # noqa: F811
    server: LiveServer,  # noqa: F811
) -> None:
    (outcome,) = world.client([{"op": "counterfactual", "request": REQUEST}])
    bridged: dict[str, Any] = outcome["response"]
    expected = rest(server, "counterfactual", REST_BODY)
    assert bridged["supported"] is expected["supported"] is True
    cells = [(c["position"]["x"], c["position"]["y"], c["p_stable"]) for c in bridged["candidates"]]
    assert cells == [(c["x"], c["y"], c["p_stable"]) for c in expected["candidates"]]
    assert (bridged["actuation"], bridged["perception"]) == (
        expected["causes"]["actuation"],
        expected["causes"]["perception"],
    )
    for key in ("p_evidence", "ess", "agreeing", "samples", "seed"):
        assert bridged[key] == expected[key], key
    means = [(m["x"], m["y"]) for m in bridged["posterior_mean"]]
    assert means == [tuple(p["mean"]) for p in expected["posterior"]]


def test_bad_evidence_comes_back_as_the_servers_error_naming_the_field(
    world: RosWorld,  # noqa: F811
) -> None:
    off_the_top = {**REQUEST, "action": [0.5, 0.0, 0.2]}
    moved_out_of_range = {**REQUEST, "moved": [7]}
    first, second = world.client(
        [
            {"op": "counterfactual", "request": off_the_top},
            {"op": "counterfactual", "request": moved_out_of_range},
        ]
    )
    assert "action" in first["error"] and "off the top face" in first["error"]
    assert "outcome.moved[0]" in second["error"]
