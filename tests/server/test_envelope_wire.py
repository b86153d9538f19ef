"""The envelope on the wire: /v1/info states it, answers count routes, mode=reference works."""

from __future__ import annotations

import httpx
import pytest

from cobra_ppm.server.launcher import running_server

THREE = {
    "blocks": [
        {"position": [0.0, 0.0, 0.0375]},
        {"position": [0.01, 0.0, 0.1125]},
        {"position": [0.015, 0.0, 0.1875]},
    ]
}
CENTIMETRE = {
    "blocks": [
        {"position": [0.0, 0.0, 0.005], "size": [0.01, 0.01, 0.01]},
        {"position": [0.003, 0.0, 0.015], "size": [0.01, 0.01, 0.01]},
    ]
}


def test_info_states_the_envelope(live_server):
    info = httpx.get(f"{live_server.http_url}/v1/info", timeout=30).json()
    envelope = info["envelope"]
    assert envelope["screen"]["block_size"] == [0.04, 0.5]
    assert envelope["thresholds_recorded_at"] == {"edge": 0.075, "gravity": -9.81}
    assert envelope["early_stop"]["rate_hz"] == [240.0, 240.0]
    assert envelope["screen_thresholds"]["stable_margin"] == 0.0025
    # the general rule's domain: null where it has no bound
    assert envelope["general"]["blocks"] == [1, 10]
    assert envelope["general"]["aspect"] is None
    assert envelope["general"]["observation_sigma_edges"] == [0.0, None]
    assert envelope["general_rule"]["height_margin"] == 0.06


def test_answers_count_the_samples_of_each_route(live_server):
    url = live_server.http_url
    fast = httpx.post(f"{url}/v1/stability", json={"tower": THREE, "samples": 30, "seed": 2})
    ref = httpx.post(
        f"{url}/v1/stability",
        json={"tower": THREE, "samples": 30, "seed": 2, "mode": "reference"},
        timeout=120,
    )
    assert fast.status_code == ref.status_code == 200
    fast_routes, ref_routes = fast.json()["routes"], ref.json()["routes"]
    assert sum(fast_routes.values()) == 30 and fast_routes["full"] < 30
    assert ref_routes == {"screen": 0, "early_stop": 0, "full": 30}
    outside = httpx.post(
        f"{url}/v1/stability", json={"tower": CENTIMETRE, "samples": 20, "seed": 2}, timeout=120
    ).json()
    assert outside["routes"] == {"screen": 0, "early_stop": 0, "full": 20}


def test_next_best_action_says_how_the_action_was_chosen(live_server):
    body = {"tower": {"blocks": THREE["blocks"][:2]}, "samples": 10, "seed": 3, "grid": [3, 3]}
    answer = httpx.post(f"{live_server.http_url}/v1/next-best-action", json=body, timeout=120)
    assert answer.status_code == 200
    data = answer.json()
    assert data["chosen_by"] in ("centroid", "best")
    assert sum(data["routes"].values()) >= 9 * 10


@pytest.mark.parametrize("mode", ["slow", 1, ""])
def test_an_unknown_mode_is_rejected_naming_the_field(live_server, mode):
    body = {"tower": THREE, "samples": 5, "seed": 1, "mode": mode}
    answer = httpx.post(f"{live_server.http_url}/v1/stability", json=body, timeout=30)
    assert answer.status_code == 422
    assert answer.json()["error"]["field"] == "mode"


def test_reference_mode_is_refused_at_once_when_its_limit_is_reached():
    with running_server(1, {"COBRA_MAX_REFERENCE_INFLIGHT": "0"}) as server:
        body = {"tower": THREE, "samples": 5, "seed": 1, "mode": "reference"}
        refused = httpx.post(f"{server.http_url}/v1/stability", json=body, timeout=30)
        assert refused.status_code == 429 and "Retry-After" in refused.headers
        assert "reference" in refused.json()["error"]["message"]
        body["mode"] = "fast"
        assert (
            httpx.post(f"{server.http_url}/v1/stability", json=body, timeout=30).status_code == 200
        )
