"""`cobra-ppm bench --quick` runs end to end and writes its figures."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_runs_at_tiny_size_and_writes_json(tmp_path):
    out = tmp_path / "bench"
    done = subprocess.run(
        [sys.executable, "-m", "cobra_ppm", "bench", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads((out / "bench.json").read_text())
    assert report["python_fast"]["stability"]["n"] == 2
    assert report["fidelity"]["next_best_action"]["verdict_agreement"] >= 0.99
    assert report["server"]["stability_throughput"]["errors"] == {}
    assert report["server"]["start_to_ready_s"] > 0
    assert "speed-up fast/reference" in done.stdout
    # the mixed load past saturation, in miniature: every request accounted for (at this
    # size the HTTP layer, not the pool, is the bottleneck, so no deadline figure here)
    overload = report["overload"]["3x"]
    assert overload["sent"] == overload["accepted"] + overload["refused"] + sum(
        overload["other"].values()
    )
    assert overload["accepted"] > 0
    assert overload["prediction"]["all"]["n"] == overload["accepted"] + overload["late_504"]
    assert "mixed load at 3x saturation" in done.stdout
    adaptive = report["adaptive"]
    rest = adaptive["rest"]
    assert rest["fixed"]["n"] == rest["adaptive"]["n"] == 2
    assert (
        rest["adaptive"]["candidate_samples_per_query"]
        < rest["fixed"]["candidate_samples_per_query"]
    )
    assert adaptive["agreement"]["towers"] == 2
    assert 0.0 <= adaptive["agreement"]["stopping_4n"]["same_stable_set"] <= 1.0
    task2 = adaptive["task2"]["isotropic"]
    assert set(task2) == {"model", "baseline", "budget", "oracle"}
    assert "Adaptive next-best action" in done.stdout
