"""``benchmarks/build_retried.py`` on a small real run: nba and nba-cf part only at a retry."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from cobra_ppm.evaluation.build_task import BuildSettings, run_build

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "build_retried.py"
SETTINGS = BuildSettings(
    trials=8, policies=("nba", "nba-cf"), samples=6, grid=(2, 2), blocks=3, retries=1
)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], Path]:
    out = tmp_path_factory.mktemp("build")
    return run_build(SETTINGS, out, progress=False), out


def test_the_plain_and_counterfactual_retries_agree_on_every_step_before_the_first_retry(
    run: tuple[dict[str, Any], Path],
) -> None:
    report, tmp_path = run
    retried = {t["trial"] for t in report["trials"] if any(s["attempt"] > 0 for s in t["steps"])}
    assert retried  # Table I's placement noise drops some first cubes off
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "build.json")],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    out = done.stdout
    assert "identical before the first retry: 8" in out
    assert f"reached a retry: nba-cf {len(retried)}, nba {len(retried)}" in out
    assert f"the other {8 - len(retried)} trials: 0 differ" in out
    assert re.search(rf"first retries paired: {len(retried)} \(\d+ with the counterfactual", out)


def test_the_retry_study_reproduces_the_runs_retries_and_scores_arms_on_common_draws(
    run: tuple[dict[str, Any], Path], tmp_path: Path
) -> None:
    from cobra_ppm.evaluation.build_task import Answers, decide
    from cobra_ppm.evaluation.retry_value import looks_of, situations, study, tower_of

    report, settings = json.loads(json.dumps(run[0])), SETTINGS
    found = situations(report)
    assert found  # Table I's placement noise drops some first cubes off
    # the recorded looks and true tower re-ask the plain retry's very decision
    first = found[0]
    _, again = decide(
        "nba", looks_of(first.retry), tower_of(first.retry["true_tower"]), None, settings,
        first.retry["seed"], Answers(None),
    )  # fmt: skip
    assert again["action"] == first.retry["action"]
    # two situations keep the test quick: the arms ask up to four queries each
    keep = {s.trial for s in found[:2]}
    report["trials"] = [t for t in report["trials"] if t["trial"] in keep]
    (tmp_path / "two.json").write_text(json.dumps(report))
    found = situations(report)
    result = study(report, draws=12, cf_samples=(6,))
    assert result["situations"] == len(found) == len(keep)
    for row in result["rows"]:
        # the counterfactual re-asked as the run asked it gives nba-cf's own retry
        assert row["actions"]["cf@6"] == row["actions"]["nba-cf"]
        assert set(row["actions"]) == {"nba", "nba-cf", "fused", "cf@6"}
        values = row["expected_stood"]
        assert all(0.0 <= v <= 1.0 for v in values.values())
        # common draws: one action is worth the same to every arm that chose it
        for arm, action in row["actions"].items():
            if action == row["actions"]["nba"]:
                assert values[arm] == values["nba"]
    assert result["paired"]["cf@6 - nba"]["n"] == len(found)
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "two.json"), "--expected", "4",
         "--out", str(tmp_path / "retry.json")],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    assert f"({len(found)} situations)" in done.stdout and "fused - nba" in done.stdout
    assert (tmp_path / "retry.json").exists()


def test_the_seen_release_is_the_true_release_through_the_worlds_perception_noise(
    run: tuple[dict[str, Any], Path],
) -> None:
    import numpy as np

    from cobra_ppm.core.geometry import placement_batch
    from cobra_ppm.core.types import PhysicsConfig, PlacedBlock
    from cobra_ppm.evaluation.noise import model_noise
    from cobra_ppm.evaluation.retry_value import seen_release, situations, tower_of

    (first, *_) = situations(run[0])
    truth = tower_of(first.failed["true_tower"])
    seen = seen_release(truth, first.failed["applied"], SETTINGS, first.trial)
    assert seen == seen_release(truth, first.failed["applied"], SETTINGS, first.trial)
    positions = np.array([b.position for b in truth.blocks])[None]
    applied = np.array(first.failed["applied"])[None]
    released = placement_batch(positions, truth, PlacedBlock(), applied, PhysicsConfig())
    error = np.subtract(seen["position"], released.positions[0, -1])
    assert np.all(np.abs(error) < 5 * np.array(SETTINGS.world_observation_sigma))
    # the arm let go at the applied (x, y): what the robot saw is near it, not the aim
    assert np.allclose(released.positions[0, -1, :2], first.failed["applied"][:2])
    assert seen["sigma"] == list(model_noise(SETTINGS.model_noise).observation_sigma)
