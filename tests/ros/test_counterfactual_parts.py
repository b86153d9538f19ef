"""The bridge's counterfactual service, the parts that need no ROS: the request mapped to
the client call in the table frame, and the answer moved back into the request's frame."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest
from cobra_ppm_ros import wire
from cobra_ppm_ros.frames import IDENTITY, Transform

from cobra_ppm_client.models import Action, Causes, CounterfactualResult, PositionPrior
from tests.ros.harness import ROS_DIR
from tests.ros.test_bridge_parts import HALF_TURN, block_msg, noise_msg, vec


def request_msg(blocks: list[Any], **fields: Any) -> Any:
    defaults: dict[str, Any] = {
        "tower": SimpleNamespace(blocks=blocks),
        "block": block_msg(),
        "noise": noise_msg(),
        "action": vec(),
        "stood": False,
        "moved": [],
        "grid_length": 0,
        "grid_width": 0,
        "samples": 0,
        "seed": 0,
    }
    return SimpleNamespace(**{**defaults, **fields})


def test_a_request_in_a_rotated_frame_becomes_the_client_call_in_the_table_frame() -> None:
    camera_to_table = Transform((0.5, 0.25, 0.0), HALF_TURN)
    request = request_msg(
        [block_msg((0.5, 0.25, 0.0375))],
        action=vec(0.484375, 0.2421875, 0.08),
        moved=[1],
        grid_length=3,
        grid_width=3,
        samples=20,
    )
    arguments = wire.counterfactual_arguments(request, camera_to_table)
    assert arguments["action"] == (0.015625, 0.0078125)
    assert arguments["tower"]["blocks"][0]["position"] == [0.0, 0.0, 0.0375]
    assert (arguments["stood"], arguments["moved"], arguments["grid"]) == (False, [1], (3, 3))
    assert (arguments["samples"], arguments["seed"], arguments["block"]) == (20, None, None)
    plain = wire.counterfactual_arguments(request_msg([block_msg()], stood=True), IDENTITY)
    assert plain["moved"] is None and plain["stood"] is True and plain["grid"] is None
    with pytest.raises(ValueError, match="grid_length, grid_width: give both"):
        wire.counterfactual_arguments(request_msg([block_msg()], grid_width=2), IDENTITY)


def test_the_answer_moves_into_the_request_frame_and_the_posterior_stays_in_the_table() -> None:
    answer = CounterfactualResult(
        supported=True,
        candidates=(Action(0.015625, 0.0, 0.25), Action(-0.015625, 0.0, 0.75)),
        posterior=(PositionPrior(0, [0.001, -0.002], [0.004, 0.005]),),
        p_evidence=0.4,
        p_evidence_interval=(0.3, 0.5),
        ess=20.0,
        agreeing=20,
        samples=50,
        samples_requested=50,
        seed=3,
        elapsed_ms=10.0,
        baseline=Action(0.0, 0.0, 0.5),
        causes=Causes(0.9, 0.6),
        routes={"screen": 40, "early_stop": 8, "full": 2},
    )
    tower = {"blocks": [{"position": [0.0, 0.0, 0.0375]}]}
    table_to_camera = Transform((0.5, 0.25, 0.0), HALF_TURN).inverse()
    found = wire.what_if(answer, wire.seat(tower, None), table_to_camera)
    assert found.candidates[0].position == pytest.approx((0.484375, 0.25, 0.1125))
    assert [c.p_stable for c in found.candidates] == [0.25, 0.75]
    assert found.baseline is not None and found.baseline.position == pytest.approx(
        (0.5, 0.25, 0.1125)
    )
    assert (found.actuation, found.perception, found.routes["full"]) == (0.9, 0.6, 2)
    assert found.posterior_mean == [(0.001, -0.002, 0.0)]
    assert found.posterior_sigma == [(0.004, 0.005, 0.0)]
    unsupported = wire.what_if(
        CounterfactualResult(False, (), (), 0.0, (0.0, 0.1), 0.0, 0, 1000, 50, 3, 9.0, "too thin"),
        wire.seat(tower, None),
        IDENTITY,
    )
    assert not unsupported.supported and unsupported.baseline is None
    assert unsupported.reason == "too thin" and unsupported.actuation == 0.0


def test_docs_show_the_counterfactual_service_as_it_is() -> None:
    text = (ROS_DIR / "cobra_ppm_ros" / "srv" / "Counterfactual.srv").read_text().rstrip()
    assert text in (ROS_DIR.parent / "docs" / "ros.md").read_text()
