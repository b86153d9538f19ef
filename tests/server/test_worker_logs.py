"""Workers log JSON lines like the server, carrying the request id; no PyBullet banner."""

from __future__ import annotations

import json

import httpx

from tests.conftest import start_server

SMALL = {"tower": {"blocks": [{"position": [0.0, 0.0, 0.0375]}]}, "samples": 4, "seed": 2}
ACTION = {**SMALL, "grid": [2, 2]}


def test_worker_log_lines_are_json_with_the_request_id_and_no_banner() -> None:
    server = start_server(workers=2, env={"COBRA_LOG_LEVEL": "debug", "COBRA_CACHE_SIZE": "0"})
    try:
        for path, body, request_id in (
            ("/v1/stability", SMALL, "stability-id-1"),
            ("/v1/next-best-action", ACTION, "action-id-2"),
        ):
            response = httpx.post(
                f"{server.http_url}{path}",
                json=body,
                headers={"x-request-id": request_id},
                timeout=60,
            )
            assert response.status_code == 200, response.text
        httpx.get(f"{server.http_url}/v1/info", timeout=10).raise_for_status()
    finally:
        assert server.stop() == 0
    text = server.log()
    assert "pybullet build time" not in text
    lines = [json.loads(line) for line in text.splitlines() if line.strip()]  # all JSON
    jobs = [entry for entry in lines if entry["logger"] == "cobra_ppm.worker"]
    by_id: dict[str, list[dict[str, object]]] = {}
    for entry in jobs:
        by_id.setdefault(str(entry.get("request_id")), []).append(entry)
    assert [e["kind"] for e in by_id["stability-id-1"]] == ["stability"]
    # one share per worker (twice if the chosen point needed an evaluation of its own)
    action_kinds = [e["kind"] for e in by_id["action-id-2"]]
    assert set(action_kinds) == {"candidates"} and len(action_kinds) in (2, 4)
    assert all(e["msg"] == "job" and e["status"] == "ok" for e in jobs if "kind" in e)
