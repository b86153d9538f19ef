"""``cobra-ppm eval``: the sub-commands parse, and a tiny run writes its outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cobra_ppm.cli import build_parser, main


def test_eval_subcommands_parse_with_their_defaults() -> None:
    parser = build_parser()
    args = parser.parse_args(["eval", "stability"])
    assert (args.towers, args.samples, args.seed, args.model_noise) == (1000, 50, 0, "isotropic")
    args = parser.parse_args(["eval", "action", "--grid", "3x4", "--trials", "7"])
    assert (args.towers, args.trials, args.grid) == (50, 7, (3, 4))
    assert parser.parse_args(["eval", "simgap"]).towers == 200
    with pytest.raises(SystemExit):
        parser.parse_args(["eval", "stability", "--model-noise", "pink"])


def test_eval_stability_tiny_run_prints_the_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "eval",
            "stability",
            "--towers",
            "3",
            "--samples",
            "4",
            "--workers",
            "1",
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["towers"] == 3
    assert (tmp_path / "stability.json").exists() and (tmp_path / "roc.png").exists()
