"""Task 1 with several looks, the K sweep, and campaigns sent to a deployed service."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from cobra_ppm.evaluation.action_task import ActionSettings, run_action
from cobra_ppm.evaluation.looks import LooksSettings, run_looks
from cobra_ppm.evaluation.model_target import ServiceTarget
from cobra_ppm.evaluation.oracle import OracleSettings, oracle_case
from cobra_ppm.evaluation.stability_task import StabilitySettings, perceive_case, run_stability


def test_k_looks_share_the_first_look_and_draw_independent_others() -> None:
    one = perceive_case((4, StabilitySettings(looks=1)))
    four = perceive_case((4, StabilitySettings(looks=4)))
    assert four["looks"][0] == one["looks"][0] == one["perceived_positions"]
    assert len(four["looks"]) == 4 and four["label"] == one["label"]
    spread = np.std(np.array(four["looks"])[:, :, 0], axis=0)
    assert np.all(spread > 0.0005)  # independent x noise on every block
    assert len(four["body"]["observations"]) == 4 and "tower" not in four["body"]
    assert "tower" in one["body"] and "observations" not in one["body"]


def test_oracle_with_k_looks_uses_their_mean_at_sigma_over_root_k() -> None:
    record = perceive_case((1, StabilitySettings(looks=8)))
    same_mean = {**record, "looks": [np.mean(record["looks"], axis=0).tolist()]}
    run = {"offset_sigma": 0.0215, "world_observation_sigma": [0.00906, 0.00216, 0.00284]}
    eight = oracle_case((1, record, run, OracleSettings(samples=20)))
    sharp = {
        **run,
        "world_observation_sigma": [s / np.sqrt(8) for s in run["world_observation_sigma"]],
    }
    one = oracle_case((1, same_mean, sharp, OracleSettings(samples=20)))
    assert eight["p_stable"] == one["p_stable"]


def test_reduced_looks_sweep_writes_a_row_per_k_with_the_oracle(tmp_path: Path) -> None:
    settings = LooksSettings(
        looks=(1, 2), towers=4, samples=6, oracle_towers=2, oracle_samples=4, seed=2
    )
    report = run_looks(settings, tmp_path, progress=False)
    assert [r["looks"] for r in report["rows"]] == [1, 2]
    for row in report["rows"]:
        assert row["oracle_towers"] == 2
        assert 0.0 <= row["oracle"]["auc"] <= 1.0 and 0.0 <= row["model"]["brier"] <= 1.0
    assert (tmp_path / "looks.png").read_bytes()[:4] == b"\x89PNG"
    assert "| 2 |" in (tmp_path / "looks.md").read_text()
    k2 = json.loads((tmp_path / "k2" / "stability.json").read_text())
    assert len(k2["towers"][0]["looks"]) == 2


def p_stables(report: dict) -> list[float]:
    return [t["p_stable"] for t in report["towers"]]


def test_stability_through_a_service_gives_the_in_process_figures_exactly(
    live_server, tmp_path: Path
) -> None:
    settings = StabilitySettings(towers=5, samples=10, seed=8, looks=2)
    local = run_stability(settings, tmp_path / "local", progress=False)
    rest = run_stability(
        settings,
        tmp_path / "rest",
        progress=False,
        service=ServiceTarget(url=live_server.http_url, concurrency=3),
    )
    grpc = run_stability(
        settings,
        tmp_path / "grpc",
        progress=False,
        service=ServiceTarget(grpc=live_server.grpc_target, concurrency=2),
    )
    assert p_stables(local) == p_stables(rest) == p_stables(grpc)
    assert local["metrics"] == rest["metrics"] == grpc["metrics"]
    assert rest["service"] == live_server.http_url


def test_action_through_a_service_gives_the_in_process_table_exactly(
    live_server, tmp_path: Path
) -> None:
    settings = ActionSettings(towers=2, trials=2, samples=6, grid=(2, 2), seed=3)
    local = run_action(settings, tmp_path / "local", progress=False)
    remote = run_action(
        settings,
        tmp_path / "remote",
        progress=False,
        service=ServiceTarget(url=live_server.http_url, concurrency=2),
    )
    assert local["table"] == remote["table"]
    assert [t["action"] for t in local["towers"]] == [t["action"] for t in remote["towers"]]
    assert [t["p_action"] for t in local["towers"]] == [t["p_action"] for t in remote["towers"]]


def test_eval_command_takes_a_grpc_target(live_server, tmp_path: Path) -> None:
    done = subprocess.run(
        [
            sys.executable, "-m", "cobra_ppm", "eval", "stability", "--towers", "3",
            "--samples", "6", "--looks", "2", "--workers", "1", "--no-progress",
            "--grpc", live_server.grpc_target, "--concurrency", "2", "--out", str(tmp_path),
        ],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["looks"] == 2 and summary["towers"] == 3
    saved = json.loads((tmp_path / "stability.json").read_text())
    assert saved["service"] == f"grpc://{live_server.grpc_target}"
