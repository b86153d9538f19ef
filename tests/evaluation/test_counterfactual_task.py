"""The twin-world check (``cobra-ppm eval counterfactual``): the scoring on known inputs,
and a bounded end-to-end run through the command (seconds)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cobra_ppm.cli import main
from cobra_ppm.evaluation.counterfactual_task import (
    CounterfactualSettings,
    paired_bootstrap,
    twin_report,
)


def test_the_paired_bootstrap_separates_a_sharp_predictor_from_a_vague_one() -> None:
    rng = np.random.default_rng(0)
    trials, cells = 60, 9
    labels = rng.random((trials, cells)) < 0.4
    sharp = np.where(labels, 0.8, 0.2) + rng.normal(0, 0.05, labels.shape)
    vague = np.full(labels.shape, 0.4) + rng.normal(0, 0.05, labels.shape)
    table = np.stack([labels.ravel(), sharp.ravel().clip(0, 1), vague.ravel().clip(0, 1)])
    trial_of = np.repeat(np.arange(trials), cells)
    found = paired_bootstrap(table, trial_of, trials, resamples=200, seed=1)
    assert found["pairs"] == trials * cells
    lo, hi = found["brier_difference_interval"]
    assert lo <= found["brier_difference"] <= hi < 0  # sharp beats vague, interval below 0
    lo, hi = found["auc_difference_interval"]
    assert 0 < lo <= found["auc_difference"] <= hi


def record(stood: bool, twins: list[bool], cf: list[float], it: list[float]) -> dict:
    return {
        "stood": stood,
        "supported": True,
        "twins": twins,
        "counterfactual": cf,
        "interventional": it,
        "twin_actuation": True,
        "twin_perception": False,
        "counterfactual_causes": {"actuation": 0.9, "perception": 0.2},
        "interventional_causes": {"actuation": 0.6, "perception": 0.6},
    }


def test_the_report_scores_failures_and_successes_apart_and_leaves_unsupported_out() -> None:
    records = [
        record(False, [False, True], [0.1, 0.9], [0.5, 0.5]),
        record(True, [True, False], [1.0, 0.0], [0.5, 0.5]),
        {**record(False, [True, True], [0.0, 0.0], [0.9, 0.9]), "supported": False},
    ]
    report = twin_report(records, CounterfactualSettings(bootstrap=20))
    grid = report["grid"]
    assert grid["failures"]["pairs"] == 2 and grid["successes"]["pairs"] == 2
    assert grid["all"]["pairs"] == 4  # the unsupported trial is out of every group
    assert grid["failures"]["brier_counterfactual"] == pytest.approx(0.01)
    assert grid["failures"]["brier_interventional"] == pytest.approx(0.25)
    assert grid["all"]["auc_counterfactual"] == 1.0 and grid["all"]["auc_interventional"] == 0.5
    actuation = report["actuation"]["all"]
    assert actuation["brier_counterfactual"] == pytest.approx(0.01)
    assert actuation["auc_counterfactual"] is None  # one class only: AUC undefined


def test_eval_counterfactual_tiny_run_writes_the_table_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = "eval counterfactual --failures 1 --successes 1 --samples 16 --grid 3x3"
    argv += " --bootstrap 20 --max-trials 12 --workers 1 --no-progress"
    code = main([*argv.split(), "--out", str(tmp_path)])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["observed_failures"] >= 1 and summary["observed_successes"] >= 1
    saved = json.loads((tmp_path / "counterfactual.json").read_text())
    for trial in saved["records"]:
        assert len(trial["twins"]) == 9 and len(trial["interventional"]) == 9
        assert trial["supported"] == ("counterfactual" in trial)
    assert summary["cost"]["counterfactual_median_s"] > 0
    assert (tmp_path / "counterfactual_metrics.png").stat().st_size > 0
    assert (tmp_path / "counterfactual_example.png").stat().st_size > 0
