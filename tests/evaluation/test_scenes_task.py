"""``cobra-ppm eval scenes``: structure families against MuJoCo truth, beside the oracle."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cobra_ppm.core.scene import read_scene, supports_of
from cobra_ppm.core.types import Noise, Tower
from cobra_ppm.evaluation.scenes_task import SHIFT, ScenesSettings, run_scenes, table, true_scene


@pytest.mark.parametrize("family", list(SHIFT))
def test_true_scenes_are_scenes_a_robot_could_see(family: str) -> None:
    rng = np.random.default_rng(5)
    exact = Noise(observation_sigma=(1e-6, 1e-6, 1e-6))
    for _ in range(5):
        scene = true_scene(family, rng)
        supports_of(scene, 1e-4, 1e-4)  # nothing floats, sinks or shares space
        read = read_scene([scene], exact)
        heights = [b.position[2] for b in read.tower.blocks]
        assert heights == sorted(heights)  # the canonical order is bottom-up


def test_a_shuffled_scene_is_listed_out_of_order_and_read_the_same() -> None:
    rng = np.random.default_rng(0)
    orders = set()
    for _ in range(6):
        scene = true_scene("shuffled", rng)
        read = read_scene([scene], Noise())
        orders.add(read.scene.order)
        again = read_scene([Tower(scene.blocks[::-1])], Noise())
        # the same scene, whatever the list (only the default target of two blocks as
        # high follows the list: the last listed, SPEC §9)
        assert again.tower.blocks == read.tower.blocks
        assert (again.tower.beneath, again.tower.supports) == (
            read.tower.beneath,
            read.tower.supports,
        )
    assert len(orders) > 1  # the lists came in several orders


def test_eval_scenes_scores_every_family_beside_the_oracle(tmp_path: Path) -> None:
    settings = ScenesSettings(scenes=1, samples=6, oracle_samples=6, seed=2)
    report = run_scenes(settings, tmp_path, progress=False)
    saved = json.loads((tmp_path / "scenes.json").read_text())
    assert set(saved["families"]) == set(SHIFT)
    records = saved["towers"]
    assert len(records) == len(SHIFT)
    for record in records:
        if "refused" in record:
            continue
        assert 0.0 <= record["p_stable"] <= 1.0 and 0.0 <= record["oracle_p_stable"] <= 1.0
        assert len(record["support"]) == record["blocks"]
    assert report["pooled"]["model"]["n"] == sum("p_stable" in r for r in records)
    lines = table(report).splitlines()
    assert len(lines) == 2 + len(SHIFT) + 1  # header, one row a family, pooled


def test_the_eval_scenes_command_writes_its_table(tmp_path: Path, capsys) -> None:
    from cobra_ppm.cli import main

    argv = ["eval", "scenes", "--scenes", "1", "--families", "two_towers", "--samples", "4"]
    code = main([*argv, "--workers", "1", "--no-progress", "--out", str(tmp_path)])
    assert code == 0
    assert "| two_towers | 1 (0) |" in (tmp_path / "scenes.md").read_text()
    assert '"scenes": 1' in capsys.readouterr().out
    assert main(["eval", "scenes", "--families", "tower", "--out", str(tmp_path)]) == 2


def test_the_command_line_names_the_structure_families_the_bench_and_the_task_draw() -> None:
    """The CLI keeps its own copy (its parser imports no numpy): the three stay one list."""
    from cobra_ppm.bench.scenes import STRUCTURES
    from cobra_ppm.cli.evaluate import _SCENE_FAMILIES

    assert _SCENE_FAMILIES == STRUCTURES == tuple(SHIFT)


def test_the_full_route_cost_benchmark_prints_its_usage() -> None:
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "scene_full_route_cost.py"
    done = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "--scenes" in done.stdout


def test_the_target_flag_takes_an_index_an_id_or_two() -> None:
    from cobra_ppm.cli import build_parser
    from cobra_ppm.cli.query import _overrides

    parser = build_parser()
    one = parser.parse_args(["next-best-action", "tower.json", "--target", "2"])
    assert _overrides(one, ("target",)) == {"target": 2}
    two = parser.parse_args(["counterfactual", "tower.json", "--target", "0", "left"])
    assert _overrides(two, ("target",)) == {"target": [0, "left"]}
