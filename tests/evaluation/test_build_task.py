"""The robot loop (SPEC §8): MuJoCo releases, common draws, the counterfactual retry.

Bounded: a handful of two-block trials at a 2 x 2 grid and a few samples.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cobra_ppm.evaluation.build_task import (
    DEFAULT_POLICIES,
    PLACED_FELL,
    POLICIES,
    STOOD,
    TOWER_FELL,
    Answers,
    BuildSettings,
    _build_trial,
    build_trial,
    build_trials,
    release,
    run_build,
)
from cobra_ppm.evaluation.model_target import ServiceTarget
from cobra_ppm.evaluation.scores import paired_difference, wilson
from cobra_ppm.evaluation.towers import column

SMALL = {"samples": 6, "grid": (2, 2), "blocks": 3}


def test_a_centred_cube_stands_and_the_settled_tower_grows() -> None:
    result = release(column(np.zeros((1, 2))), np.array([0.0, 0.0, 0.0]))
    assert result.outcome == STOOD and result.moved == ()
    assert len(result.tower) == 2
    assert result.tower.blocks[1].position[2] == pytest.approx(0.1125, abs=2e-3)


def test_a_cube_released_past_the_edge_falls_off_alone_and_is_removed() -> None:
    result = release(column(np.zeros((1, 2))), np.array([0.06, 0.0, 0.0]))
    assert result.outcome == PLACED_FELL and result.moved == (1,)
    assert len(result.tower) == 1


def test_a_cube_that_tips_the_block_below_is_a_fallen_tower() -> None:
    tower = column(np.array([[0.0, 0.0], [0.03, 0.0]]))  # top block 3 cm out
    result = release(tower, np.array([0.06, 0.0, 0.0]))  # joint COM 4.5 cm out: tips
    assert result.outcome == TOWER_FELL
    assert 1 in result.moved and 2 in result.moved


def test_paired_difference_is_zero_on_identical_outcomes_and_excludes_zero_when_one_wins() -> None:
    same = np.array([1, 0, 1, 1, 0] * 10, dtype=bool)
    tie = paired_difference(same, same)
    assert tie["difference"] == 0.0
    assert tie["interval"][0] < 0.0 < tie["interval"][1]
    better = same | np.array([0, 1, 0, 0, 1] * 10, dtype=bool)  # wins every pair it differs
    win = paired_difference(better, same)
    assert win["difference"] == pytest.approx(0.4)
    assert 0.0 < win["interval"][0] < 0.4 < win["interval"][1] <= 1.0
    assert win["first_only"] == 20 and win["second_only"] == 0
    low, high = wilson(7, 10)
    assert low < 0.7 < high


def test_every_policy_sees_the_same_perception_and_placement_draws() -> None:
    settings = BuildSettings(trials=1, retries=2, seed=4, **SMALL)
    records = {p: build_trial((0, p, settings, None)) for p in POLICIES}
    first = {p: r["steps"][0] for p, r in records.items()}
    noise = {p: np.subtract(s["applied"][:2], s["action"]) for p, s in first.items()}
    for p in POLICIES:
        assert noise[p] == pytest.approx(noise["centre"], abs=1e-12)
        assert records[p]["placed"] == len(records[p]["steps"]) >= 1
        assert 2 <= records[p]["height"] + records[p]["fell"] <= 3
    # nba and nba-cf decide their first placement from the same body: the same answer
    assert first["nba"]["action"] == first["nba-cf"]["action"]
    assert first["centre"]["latency_s"] == 0.0 and first["nba"]["latency_s"] > 0.0


def test_a_trials_policies_sharing_answers_build_what_each_builds_alone() -> None:
    settings = BuildSettings(trials=1, retries=1, seed=3, policies=POLICIES, **SMALL)
    shared = build_trials((0, settings, None))
    alone = [build_trial((0, p, settings, None)) for p in POLICIES]

    def built(record: dict) -> list:
        return [(s["action"], s["applied"], s["outcome"], s["seed"]) for s in record["steps"]]

    assert [r["policy"] for r in shared] == list(POLICIES)
    assert [built(r) for r in shared] == [built(r) for r in alone]
    # nba-cf's first decision is nba's body: answered once, its latency carried over
    nba, cf = shared[POLICIES.index("nba")], shared[POLICIES.index("nba-cf")]
    assert nba["steps"][0]["reused"] is False and cf["steps"][0]["reused"] is True
    assert cf["steps"][0]["latency_s"] == nba["steps"][0]["latency_s"] > 0.0
    assert not any(s.get("reused") for s in alone[POLICIES.index("nba-cf")]["steps"])


def test_truth_centre_aims_at_the_true_top_centre_and_centre_at_the_perceived_one() -> None:
    settings = BuildSettings(trials=1, retries=1, seed=5, **SMALL)
    for index in range(3):
        rule = build_trial((index, "truth-centre", settings, None))
        centre = build_trial((index, "centre", settings, None))
        for step in rule["steps"]:
            assert step["action"] == step["true_top"]  # no perception error
            assert step["latency_s"] == 0.0 and step["p_stable"] is None
        # the first release: the same true cube and the same draws; only the aim differs,
        # by the perception error, and the applied placements differ by exactly that
        first, seen = rule["steps"][0], centre["steps"][0]
        assert seen["action"] == seen["perceived_top"] != first["action"]
        assert np.subtract(seen["applied"][:2], first["applied"][:2]) == pytest.approx(
            np.subtract(seen["perceived_top"], first["true_top"]), abs=1e-12
        )


def test_truth_centre_is_not_a_default_and_the_defaults_are_the_five_compared_before() -> None:
    assert DEFAULT_POLICIES == ("centre", "nba", "nba-adaptive", "nba-cf", "truth")
    assert BuildSettings().policies == DEFAULT_POLICIES
    assert set(POLICIES) - set(DEFAULT_POLICIES) == {"truth-centre"}


def test_the_summary_pairs_truth_with_truth_centre_and_truth_centre_with_centre(
    tmp_path: Path,
) -> None:
    settings = BuildSettings(trials=2, policies=("centre", "truth", "truth-centre"), **SMALL)
    report = run_build(settings, tmp_path, progress=False)
    assert set(report["summary"]["paired_at_top"]) == {
        "truth - truth-centre",
        "truth-centre - centre",
    }
    table = report["summary"]["policies"]
    assert table["truth-centre"]["decision_latency_s"] is None
    assert table["truth"]["decision_latency_s"]["decisions"] >= 2
    rule = report["summary"]["decisions_by_level"]["truth-centre"]["1"]
    assert rule["offset_from_true_m"] == 0.0 and rule["model_p_stable"] is None
    assert "| truth-centre | 1 |" in (tmp_path / "build.md").read_text()


def test_the_counterfactual_retry_carries_the_failures_posterior_as_prior() -> None:
    # the default placement noise often drops the first cube off; find a trial that does
    settings = BuildSettings(trials=1, retries=1, seed=0, **SMALL)
    for index in range(12):
        record = build_trial((index, "nba-cf", settings, None))
        if record["steps"][0]["outcome"] == PLACED_FELL:
            break
    else:
        pytest.fail("no placed-fell first step in 12 trials")
    failed, retry = record["steps"][0], record["steps"][1]
    assert failed["counterfactual"]["latency_s"] > 0.0
    if failed["counterfactual"]["supported"]:
        assert 0.0 <= failed["counterfactual"]["causes"]["actuation"] <= 1.0
    assert retry["attempt"] == 1 and retry["level"] == failed["level"]
    assert retry["prior"] == failed["counterfactual"]["supported"]
    plain = build_trial((index, "nba", settings, None))
    assert plain["steps"][1]["prior"] is False and "counterfactual" not in plain["steps"][0]
    # the retry differs by its prior only: the same looks, the same query seed
    assert [s["seed"] for s in plain["steps"][:2]] == [s["seed"] for s in record["steps"][:2]]
    assert plain["steps"][1]["looks"] == retry["looks"]
    # --cf-samples: the counterfactual is asked for that many, the decisions are not
    asked: list[tuple[str, int]] = []

    class Recording(Answers):
        def ask(self, method: Any, body: dict[str, Any]) -> Any:
            asked.append((method, body["samples"]))
            return super().ask(method, body)

    more = _build_trial(index, "nba-cf", replace(settings, cf_samples=60), Recording(None))
    assert ("counterfactual", 60) in asked
    assert {n for m, n in asked if m == "next_best_action"} == {settings.samples}
    assert more["steps"][0]["counterfactual"]["samples"] >= 60
    assert more["steps"][0]["counterfactual"]["seed"] == failed["counterfactual"]["seed"]


def test_run_build_writes_the_table_the_plot_and_the_paired_intervals(tmp_path: Path) -> None:
    settings = BuildSettings(trials=2, policies=("centre", "nba", "nba-cf"), **SMALL)
    report = run_build(settings, tmp_path, progress=False)
    table = report["summary"]["policies"]
    assert set(table) == {"centre", "nba", "nba-cf"}
    for row in table.values():
        assert set(row["reach"]) == {"2", "3"}
        assert row["reach"]["3"]["successes"] <= row["reach"]["2"]["successes"] <= 2
        lo, hi = row["reach"]["3"]["interval"]
        assert 0.0 <= lo <= row["reach"]["3"]["rate"] <= hi <= 1.0
    assert table["centre"]["decision_latency_s"] is None
    assert table["nba"]["decision_latency_s"]["decisions"] >= 4
    by_level = table["nba"]["decision_latency_by_level_s"]
    assert set(by_level) == {"1", "2"} and by_level["1"]["decisions"] >= 2
    assert set(report["summary"]["paired_at_top"]) == {
        "nba - centre",
        "nba-cf - centre",
        "nba-cf - nba",
    }
    levels = report["summary"]["decisions_by_level"]
    assert levels["centre"]["1"]["model_p_stable"] is None
    assert levels["centre"]["1"]["offset_from_perceived_m"] == 0.0  # it aims at what it sees
    nba_first = levels["nba"]["1"]
    assert nba_first["releases"] >= 2 and 0.0 <= nba_first["stood"] <= 1.0
    assert 0.0 <= nba_first["model_p_stable"] <= 1.0 and 0.0 <= nba_first["feasible"] <= 1.0
    assert nba_first["offset_from_true_m"] > 0.0  # perception noise: the true top is elsewhere
    assert "| nba | 1 |" in (tmp_path / "build.md").read_text()
    saved = json.loads((tmp_path / "build.json").read_text())
    assert len(saved["trials"]) == 6
    assert (tmp_path / "build.png").stat().st_size > 0
    assert "P(height ≥ 3)" in (tmp_path / "build.md").read_text()


def test_settings_refuse_an_unknown_policy_and_a_height_already_reached() -> None:
    with pytest.raises(ValueError, match="unknown policies"):
        BuildSettings(policies=("centre", "greedy"))
    with pytest.raises(ValueError, match="blocks must exceed"):
        BuildSettings(blocks=1)
    with pytest.raises(ValueError, match="cf_samples must be at least 1"):
        BuildSettings(cf_samples=0)


def test_build_through_a_service_gives_the_in_process_trials(live_server, tmp_path: Path) -> None:
    settings = BuildSettings(trials=1, policies=("nba", "nba-cf"), seed=2, **SMALL)
    local = run_build(settings, tmp_path / "local", progress=False)
    remote = run_build(
        settings,
        tmp_path / "remote",
        progress=False,
        service=ServiceTarget(url=live_server.http_url),
    )

    def strip(report: dict) -> list:
        return [
            [(s["action"], s["applied"], s["outcome"]) for s in t["steps"]]
            for t in report["trials"]
        ]

    assert strip(local) == strip(remote)
    assert remote["service"] == live_server.http_url


def test_eval_build_command_over_grpc(live_server, tmp_path: Path) -> None:
    done = subprocess.run(
        [
            sys.executable, "-m", "cobra_ppm", "eval", "build", "--trials", "1",
            "--blocks", "2", "--samples", "6", "--grid", "2x2", "--policies", "centre", "nba",
            "truth-centre", "--workers", "1", "--no-progress", "--grpc", live_server.grpc_target,
            "--out", str(tmp_path),
        ],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert set(summary["summary"]["policies"]) == {"centre", "nba", "truth-centre"}
    assert "P(height ≥ 2)" in done.stderr
    saved = json.loads((tmp_path / "build.json").read_text())
    assert saved["service"] == f"grpc://{live_server.grpc_target}"


def test_eval_build_refuses_bad_settings_by_name(tmp_path: Path) -> None:
    done = subprocess.run(
        [
            sys.executable, "-m", "cobra_ppm", "eval", "build", "--blocks", "1",
            "--out", str(tmp_path),
        ],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode != 0
    assert "blocks must exceed" in done.stderr
