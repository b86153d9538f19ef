"""Reduced runs of every evaluation protocol: seconds each, real engines, real files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cobra_ppm.evaluation.action_oracle import ActionOracleSettings, run_action_oracle
from cobra_ppm.evaluation.action_task import ActionSettings, run_action
from cobra_ppm.evaluation.heatmap import HeatmapSettings, run_heatmap
from cobra_ppm.evaluation.oracle import OracleSettings, posterior, run_oracle
from cobra_ppm.evaluation.simgap import SimGapSettings, run_simgap
from cobra_ppm.evaluation.stability_task import StabilitySettings, run_stability, stability_case

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def is_png(path: Path) -> bool:
    return path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 5_000


def test_reduced_stability_run_writes_figures_json_and_pngs(tmp_path: Path) -> None:
    settings = StabilitySettings(towers=6, samples=8, seed=3)
    report = run_stability(settings, tmp_path, progress=False)
    saved = json.loads((tmp_path / "stability.json").read_text())
    assert saved["metrics"]["n"] == 6
    assert [t["index"] for t in saved["towers"]] == list(range(6))
    assert 0.0 <= saved["metrics"]["auc"] <= 1.0
    assert 0.0 <= saved["metrics"]["brier"] <= 1.0
    assert (
        saved["metrics"]["youden"]["tp"] + saved["metrics"]["youden"]["fn"]
        == (report["metrics"]["positives"])
    )
    assert all(is_png(tmp_path / f) for f in ("roc.png", "pr.png", "reliability.png"))


def test_stability_case_gives_the_same_answer_whatever_ran_before() -> None:
    settings = StabilitySettings(towers=3, samples=8, seed=5)
    first = stability_case((2, settings))
    stability_case((0, settings))
    assert stability_case((2, settings)) == first


def test_reduced_action_run_counts_every_execution(tmp_path: Path) -> None:
    settings = ActionSettings(towers=2, trials=3, samples=6, grid=(2, 2), seed=1)
    report = run_action(settings, tmp_path, progress=False)
    table = json.loads((tmp_path / "action.json").read_text())["table"]
    assert set(table) == {"isotropic", "anisotropic", "none"}
    for policy in ("model", "baseline"):
        row = table["isotropic"][policy]
        assert row["successes"] + row["failures"] == 2 * 3
        assert row["rate"] == pytest.approx(row["successes"] / 6)
        assert table["none"][policy]["successes"] + table["none"][policy]["failures"] == 2
    assert len(report["towers"][0]["executions"]["anisotropic"]["model"]) == 3


def test_reduced_heatmap_writes_both_noise_levels(tmp_path: Path) -> None:
    settings = HeatmapSettings(samples=6, grid=(2, 2), truth_grid=3, truth_trials=2)
    report = run_heatmap(settings, tmp_path, progress=False)
    assert [p["level"] for p in report["panels"]] == ["low", "high"]
    for panel in report["panels"]:
        assert len(panel["predicted"]) == 2 and len(panel["predicted"][0]) == 2
        assert len(panel["truth"]["success"]) == 3
    assert is_png(tmp_path / "heatmap.png")


def test_reduced_simgap_reports_agreement_and_tipping_offsets(tmp_path: Path) -> None:
    report = run_simgap(SimGapSettings(towers=3, seed=2), tmp_path, progress=False)
    assert report["overall"]["n"] == 6
    assert 0.0 <= report["overall"]["agreement"] <= 1.0
    tipping = report["tipping_offset_m"]
    # both engines tip a cube on a cube within 1.5 mm of the rigid-body 3.75 cm
    assert tipping["pybullet"] == pytest.approx(0.0375, abs=0.0015)
    assert tipping["mujoco"] == pytest.approx(0.0375, abs=0.0015)
    assert (tmp_path / "simgap.json").exists()


def test_oracle_posterior_of_one_free_block_is_the_conjugate_answer() -> None:
    s, sigma, z = 0.02, 0.01, 0.03
    mean, cov = posterior(np.array([0.005, z]), s, sigma)
    shrink = s**2 / (s**2 + sigma**2)
    assert mean.tolist() == pytest.approx([0.0, z * shrink])
    assert cov[1, 1] == pytest.approx(s**2 * sigma**2 / (s**2 + sigma**2))
    assert cov[0].tolist() == [0.0, 0.0]


def test_oracle_scores_a_saved_run(tmp_path: Path) -> None:
    run_stability(StabilitySettings(towers=3, samples=4, seed=4), tmp_path, progress=False)
    report = run_oracle(
        tmp_path / "stability.json", OracleSettings(samples=5), tmp_path / "o", progress=False
    )
    assert [t["index"] for t in report["towers"]] == [0, 1, 2]
    assert all(t["p_stable"] in {0.0, 0.2, 0.4, 0.6, 0.8, 1.0} for t in report["towers"])


def test_action_oracle_finds_near_certain_placements_on_aligned_cubes(tmp_path: Path) -> None:
    run = {"towers": [{"index": 0, "true_positions": [[0, 0, 0.0375], [0, 0, 0.1125]]}]}
    source = tmp_path / "action.json"
    source.write_text(json.dumps(run))
    settings = ActionOracleSettings(grid=3, trials=20, confirm_trials=10)
    report = run_action_oracle(source, settings, tmp_path, progress=False)
    # the best cell of an aligned pair is the centre, and it nearly always stands
    assert report["towers"][0]["best_xy"] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert report["rate"] >= 0.75
