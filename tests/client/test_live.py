"""Both clients, sync and async, against a real local server (``cobra-ppm serve``):
the same numbers as the Python API for the same seed, errors naming the field,
deadlines enforced, and the CLI on top."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from typing import Any

import pytest

from cobra_ppm_client import (
    AsyncGrpcClient,
    AsyncHttpClient,
    GrpcClient,
    HttpClient,
    InvalidArgument,
    NextBestActionResult,
    Overloaded,
    StabilityResult,
)

OVERHANG = {
    "blocks": [
        {"position": [0.0, 0.0, 0.0375]},
        {"position": [0.025, 0.0, 0.1125]},
        {"position": [0.055, 0.0, 0.1875]},
    ]
}
OFFSET = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.025, 0.01, 0.1125]}]}
SAMPLES = 8
GRID = (3, 3)


def without_elapsed(answer: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in answer.items() if k != "elapsed_ms"}


@pytest.fixture(scope="module")
def expected_stability(reasoner: Any) -> dict[str, Any]:
    return without_elapsed(
        reasoner.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True).to_dict()
    )


@pytest.fixture(scope="module")
def expected_action(reasoner: Any) -> dict[str, Any]:
    return without_elapsed(
        reasoner.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5).to_dict()
    )


def test_http_stability_matches_the_python_api(
    server: Any, expected_stability: dict[str, Any]
) -> None:
    with HttpClient(server.http_url) as client:
        result = client.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True)
    assert isinstance(result, StabilityResult)
    assert without_elapsed(result.to_dict()) == expected_stability
    assert 0.0 <= result.p_stable <= 1.0 and result.samples == SAMPLES
    assert result.elapsed_ms > 0


def test_http_next_best_action_matches_the_python_api(
    server: Any, expected_action: dict[str, Any]
) -> None:
    with HttpClient(server.http_url) as client:
        result = client.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5)
    assert isinstance(result, NextBestActionResult)
    assert without_elapsed(result.to_dict()) == expected_action
    assert len(result.candidates) == GRID[0] * GRID[1]


def test_grpc_stability_matches_the_python_api(
    server: Any, expected_stability: dict[str, Any]
) -> None:
    with GrpcClient(server.grpc_target) as client:
        result = client.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True)
    assert without_elapsed(result.to_dict()) == expected_stability


def test_grpc_next_best_action_matches_the_python_api(
    server: Any, expected_action: dict[str, Any]
) -> None:
    with GrpcClient(server.grpc_target) as client:
        result = client.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5)
    assert without_elapsed(result.to_dict()) == expected_action


def test_async_clients_match_the_python_api(
    server: Any, expected_stability: dict[str, Any], expected_action: dict[str, Any]
) -> None:
    async def run() -> list[dict[str, Any]]:
        async with (
            AsyncHttpClient(server.http_url) as http,
            AsyncGrpcClient(server.grpc_target) as grpc_client,
        ):
            answers = await asyncio.gather(
                http.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True),
                grpc_client.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True),
                http.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5),
                grpc_client.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5),
            )
        return [without_elapsed(a.to_dict()) for a in answers]

    http_s, grpc_s, http_a, grpc_a = asyncio.run(run())
    assert http_s == grpc_s == expected_stability
    assert http_a == grpc_a == expected_action


def test_an_omitted_seed_is_picked_by_the_server_and_reproduces(server: Any) -> None:
    with HttpClient(server.http_url) as http, GrpcClient(server.grpc_target) as grpc_client:
        first = http.stability(OVERHANG, samples=SAMPLES)
        again = grpc_client.stability(OVERHANG, samples=SAMPLES, seed=first.seed)
    assert 0 <= first.seed < 2**63
    assert without_elapsed(again.to_dict()) == without_elapsed(first.to_dict())


@pytest.mark.parametrize("transport", ["http", "grpc"])
def test_a_validation_error_names_the_field(server: Any, transport: str) -> None:
    client = HttpClient(server.http_url) if transport == "http" else GrpcClient(server.grpc_target)
    bad = {"blocks": [{"position": [0.0, 0.0, 0.0375], "mass": -1.0}]}
    with client:
        with pytest.raises(InvalidArgument) as caught:
            client.stability(bad, samples=SAMPLES, seed=1)
        assert caught.value.field == "tower.blocks[0].mass"
        assert "tower.blocks[0].mass" in caught.value.message
        with pytest.raises(InvalidArgument) as caught:
            client.stability(OVERHANG, samples=0)
        assert caught.value.field == "samples"


def test_async_validation_errors_name_the_field(server: Any) -> None:
    async def run(client: Any) -> InvalidArgument:
        async with client:
            try:
                await client.next_best_action(OFFSET, grid=(0, 3), samples=SAMPLES)
            except InvalidArgument as error:
                return error
        raise AssertionError("no error")

    for client in (AsyncHttpClient(server.http_url), AsyncGrpcClient(server.grpc_target)):
        error = asyncio.run(run(client))
        assert error.field is not None and error.field.startswith("grid")


@pytest.mark.parametrize("transport", ["http", "grpc"])
def test_a_deadline_too_short_for_the_work_is_refused_at_once(server: Any, transport: str) -> None:
    """Admission prices the query past 0.8 x its 50 ms deadline: Overloaded at once,
    saying why, instead of a 504 after the client waited the deadline out."""
    client = HttpClient(server.http_url) if transport == "http" else GrpcClient(server.grpc_target)
    with client:
        try:
            client.next_best_action(OFFSET, grid=(5, 5), samples=50, seed=1, timeout=0.05)
        except Overloaded as error:
            assert "its own computation" in error.message
            assert error.retry_after is not None and error.retry_after > 0
        except Exception as error:  # keep the server's side of the story in the report
            log = server.log()[-6000:] if hasattr(server, "log") else ""
            raise AssertionError(f"{error!r} instead of Overloaded\n{log}") from error
        else:
            raise AssertionError("a 50 ms deadline was met by a 5 x 5 x 50 query")


def test_info_is_the_same_document_on_both_transports(server: Any) -> None:
    with HttpClient(server.http_url) as http, GrpcClient(server.grpc_target) as grpc_client:
        rest_info, grpc_info = http.info(), grpc_client.info()
        assert http.ready() is True
    assert set(rest_info) == set(grpc_info)
    assert rest_info


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cobra_ppm", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_cli_stability_json_gives_the_python_api_numbers(
    server: Any, expected_stability: dict[str, Any]
) -> None:
    out = cli(
        "stability", "example:overhang_3", "--url", server.http_url,
        "--samples", str(SAMPLES), "--seed", "11", "--return-samples", "--json",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    answer = without_elapsed(json.loads(out.stdout))
    # the example carries block ids; ids do not change the numbers, the support names them
    assert [entry.pop("id") for entry in answer["support"]] == ["bottom", "middle", "top"]
    assert answer == expected_stability


def test_cli_next_best_action_table_over_grpc(server: Any, tmp_path: Any) -> None:
    request = tmp_path / "request.json"
    request.write_text(json.dumps({"tower": OFFSET, "grid": [3, 3], "samples": 4, "seed": 5}))
    out = cli("next-best-action", str(request), "--grpc", server.grpc_target, "--samples", "8")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("action    x=")
    assert any(line.startswith("baseline  x=+0.0250 m  y=+0.0100 m") for line in lines)
    assert "p_stable over the 3 x 3 grid" in out.stdout
    assert "samples   8   seed 5" in out.stdout  # the flag won over the file's samples


def test_cli_reports_a_validation_error_with_its_field(server: Any) -> None:
    out = cli("stability", "example:aligned_3", "--url", server.http_url, "--samples", "0")
    assert out.returncode == 1
    assert "(field: samples)" in out.stderr
