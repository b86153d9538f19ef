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
    from dataclasses import replace

    import numpy as np

    from cobra_ppm.evaluation.build_task import Answers, _counterfactual_prior, decide
    from cobra_ppm.evaluation.noise import placement_sigma
    from cobra_ppm.evaluation.retry_value import (
        expected_stood,
        failure_query,
        looks_of,
        rescored,
        situations,
        study,
        tower_of,
    )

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
    # and the failure's counterfactual as nba-cf asked it: the same seed by the loop's
    # rule, the same draws (ESS, p_evidence, causes), for every situation of the run
    for situation in found:
        recorded = situation.cf_failed
        assert recorded is not None
        body, seed, fell = failure_query(situation, settings)
        rule = replace(situation, cf_failed=None)
        assert failure_query(rule, settings)[1] == seed == recorded["seed"]
        scratch = dict(situation.failed)
        _counterfactual_prior(body, scratch, fell, settings, Answers(None), seed)
        asked = scratch["counterfactual"]
        keys = ("supported", "samples", "ess", "p_evidence", "causes")
        assert {k: asked[k] for k in keys} == {k: recorded[k] for k in keys}
    assert any(s.cf_failed and s.cf_failed["supported"] for s in found)
    # two situations keep the test quick: the arms ask up to four queries each
    keep = {s.trial for s in found[:2]}
    report["trials"] = [t for t in report["trials"] if t["trial"] in keep]
    (tmp_path / "two.json").write_text(json.dumps(report))
    found = situations(report)
    # another run's nba-cf retries, where its nba trials are this run's: here the run itself
    again = rescored(report, report, "again")
    assert sorted(again) == sorted(keep)
    other = json.loads(json.dumps(report))
    for trial in other["trials"]:
        trial["steps"][0]["applied"][0] += 0.01  # another placement draw: not the same trials
    with pytest.raises(ValueError, match="step for step"):
        rescored(report, other, "other")
    result = study(report, draws=12, cf_samples=(6,), extra={"again": again})
    assert result["situations"] == len(found) == len(keep)
    for row in result["rows"]:
        # the counterfactual re-asked as the run asked it gives nba-cf's own retry
        assert row["actions"]["cf@6"] == row["actions"]["nba-cf"] == row["actions"]["again"]
        assert set(row["actions"]) == {"nba", "nba-cf", "fused", "cf@6", "again"}
        values = row["expected_stood"]
        assert all(0.0 <= v <= 1.0 for v in values.values())
        # common draws: every arm is released on the situation's own seeded draws
        retry = next(s.retry for s in found if s.trial == row["trial"])
        w = np.random.default_rng([0, row["trial"]]).normal(size=(12, 3))
        sigma = np.asarray(placement_sigma(settings.placement_noise))
        truth = tower_of(retry["true_tower"])
        for arm, action in row["actions"].items():
            assert values[arm] == expected_stood(truth, action, sigma, w)
    assert result["paired"]["cf@6 - nba"]["n"] == len(found)
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "two.json"), "--expected", "4",
         "--rescore", str(tmp_path / "two.json"), "--out", str(tmp_path / "retry.json")],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    assert f"({len(found)} situations)" in done.stdout and "fused - nba" in done.stdout
    assert f"retries, on {len(found)} situations" in done.stdout and "rescored - nba" in done.stdout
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
    assert seen["sigma"] == list(model_noise(SETTINGS.model_noise).observation_sigma)
