"""examples/robot_loop.py against a real server on loopback: one short trial each way."""

from __future__ import annotations

import importlib.util
import io
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot_loop.py"
SHORT = ["--samples", "6", "--grid", "2", "2"]


def _example() -> ModuleType:
    spec = importlib.util.spec_from_file_location("robot_loop", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(*args: str) -> dict:
    done = subprocess.run(
        [sys.executable, str(EXAMPLE), *args, *SHORT],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_example_builds_in_mujoco_over_rest(live_server) -> None:
    run = _run("--url", live_server.http_url, "--robot", "mujoco", "--blocks", "3")
    assert run["robot"] == "MuJoCoRobot"
    assert 1 <= run["height"] <= 3 and run["placed"] == len(run["steps"]) >= 1
    for step in run["steps"]:
        assert 0.0 <= step["p_stable"] <= 1.0 and step["latency_s"] > 0.0
    if not run["fell"] and run["steps"][-1]["stood"]:
        assert run["height"] == 3


def test_the_example_runs_the_static_robot_over_grpc(live_server) -> None:
    run = _run("--grpc", live_server.grpc_target, "--robot", "static", "--blocks", "2")
    assert run["robot"] == "StaticRobot" and run["target"] == 2
    assert run["steps"][0]["level"] == 1


def test_a_block_that_falls_off_alone_is_retried_with_the_counterfactual_posterior(
    live_server,
) -> None:
    example = _example()

    class Clumsy(example.MuJoCoRobot):  # type: ignore[name-defined,misc]
        """Misses the first placement by 6 cm: the cube really falls off in MuJoCo."""

        missed = False

        def place(self, x: float, y: float):  # type: ignore[no-untyped-def]
            if not self.missed:
                self.missed = True
                return super().place(x + 0.06, y)
            return super().place(x, y)

    from cobra_ppm_client import HttpClient

    with HttpClient(live_server.http_url) as client:
        run = example.build(
            client, Clumsy(seed=1), blocks=2, retries=1, samples=6, grid=(2, 2), log=io.StringIO()
        )
    failed, retry = run["steps"][0], run["steps"][1]
    assert not failed["stood"] and failed["moved"] == [1]
    assert failed["counterfactual"]["supported"] is True
    assert retry["attempt"] == 1 and retry["with_prior"] is True
    assert run["placed"] == 2
