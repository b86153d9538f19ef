"""``benchmarks/build_retried.py`` on a small real run: nba and nba-cf part only at a retry."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from cobra_ppm.evaluation.build_task import BuildSettings, run_build

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "build_retried.py"


def test_the_plain_and_counterfactual_retries_agree_on_every_step_before_the_first_retry(
    tmp_path: Path,
) -> None:
    settings = BuildSettings(
        trials=8, policies=("nba", "nba-cf"), samples=6, grid=(2, 2), blocks=3, retries=1
    )
    report = run_build(settings, tmp_path, progress=False)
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
