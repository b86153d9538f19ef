"""Noise calibration: Table I recovered from simulated pairs, normality, bad files, the file."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from cobra_ppm.core.calibration import (
    CalibrationError,
    calibrate,
    calibrate_file,
    normality_test,
    read_noise_file,
    read_pairs,
    write_noise_file,
)
from cobra_ppm.core.queries import stability_query
from cobra_ppm.core.types import Noise
from cobra_ppm.evaluation.noise import (
    TABLE_I_ACTION_SIGMA,
    TABLE_I_OBSERVATION_SIGMA,
    simulated_pairs,
)
from cobra_ppm.server.settings import Settings

HEADER = "true_x,true_y,true_z,measured_x,measured_y,measured_z"


def write_pairs(path, kind="measurement", pairs=200, seed=0):
    reference, observed = simulated_pairs(kind, pairs, np.random.default_rng(seed))
    cols = (
        HEADER
        if kind == "measurement"
        else HEADER.replace("true", "commanded").replace("measured", "achieved")
    )
    rows = [
        ",".join(f"{v:.7f}" for v in (*r, *o)) for r, o in zip(reference, observed, strict=True)
    ]
    path.write_text(cols + "\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    ("kind", "truth"),
    [("measurement", TABLE_I_OBSERVATION_SIGMA), ("placement", TABLE_I_ACTION_SIGMA)],
)
def test_200_table_i_pairs_recover_each_sigma_inside_its_bootstrap_interval(tmp_path, kind, truth):
    report = calibrate_file(write_pairs(tmp_path / "p.csv", kind), kind)
    for axis in range(3):
        lo, hi = report["sigma_interval"][axis]
        assert lo < report["sigma"][axis] < hi
        assert lo < truth[axis] < hi  # the interval covers the true sigma
        assert abs(report["sigma"][axis] - truth[axis]) < 0.15 * truth[axis]


def test_sigma_intervals_cover_the_truth_about_95_percent_of_the_time():
    rng = np.random.default_rng(7)
    sigma = np.array(TABLE_I_OBSERVATION_SIGMA)
    covered = []
    for rep in range(150):
        errors = rng.normal(size=(200, 3)) * sigma
        report = calibrate(errors, resamples=500, seed=rep)
        covered += [
            lo < s < hi for (lo, hi), s in zip(report["sigma_interval"], sigma, strict=True)
        ]
    rate = float(np.mean(covered))  # 450 intervals: binomial s.e. about 1 %
    assert 0.89 < rate < 0.99


def test_normality_test_accepts_gaussian_errors_and_rejects_skewed_or_flat_ones():
    rng = np.random.default_rng(3)
    gaussian = [normality_test(rng.normal(size=400)).p_value for _ in range(40)]
    assert np.mean(np.array(gaussian) < 0.05) < 0.2  # about 5 % false alarms
    assert normality_test(rng.exponential(size=400)).p_value < 1e-6
    assert normality_test(rng.uniform(size=400)).p_value < 1e-3
    # symmetric about its mean: the statistic does not depend on shift or scale
    x = rng.normal(size=100)
    assert normality_test(3 * x + 1).statistic == pytest.approx(normality_test(x).statistic)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("", "line 1: is empty"),
        (
            "true_x,true_y,true_z,measured_x,measured_y\n1,2,3,4,5\n",
            "line 1: missing column measured_z",
        ),
        (
            HEADER + "\n" + "0,0,0,0,0,0\n" * 3 + "0,0,0,0,abc,0\n",
            "line 5, column measured_y: not a number: 'abc'",
        ),
        (HEADER + "\n0,0,0,0,0,nan\n", "line 2, column measured_z: not a finite number"),
        (HEADER + "\n0,0,0,0,0\n", "line 2: has 5 fields; the header has 6"),
        (HEADER + "\n" + "0,0,0,0,0,0\n" * 5, "holds 5 pairs; calibration needs 20"),
    ],
)
def test_bad_recordings_name_the_line_and_column(tmp_path, text, words):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(CalibrationError) as caught:
        read_pairs(path, "measurement")
    assert words in str(caught.value)
    assert str(path) in str(caught.value)


def test_noise_file_holds_both_calibrations_and_requests_still_override(tmp_path):
    out = tmp_path / "noise.json"
    measured = calibrate_file(write_pairs(tmp_path / "m.csv"), "measurement")
    placed = calibrate_file(write_pairs(tmp_path / "a.csv", "placement", seed=1), "placement")
    write_noise_file(out, measured)
    write_noise_file(out, placed)
    noise = read_noise_file(out)
    assert noise.observation_sigma == tuple(measured["sigma"])
    assert noise.action_sigma == tuple(placed["sigma"])
    assert noise.action_mean == tuple(placed["mean"])
    defaults = Settings(noise_file=str(out)).defaults()
    assert defaults.noise == noise
    body = {"tower": {"blocks": [{"position": [0, 0, 0.0375]}]}}
    assert stability_query(body, defaults).noise == noise
    mine = stability_query({**body, "noise": {"observation_sigma": 0.01}}, defaults).noise
    assert mine.observation_sigma == (0.01,) * 3 and mine.action_sigma == noise.action_sigma


def test_a_bad_noise_file_stops_the_settings_naming_the_field(tmp_path):
    out = tmp_path / "noise.json"
    out.write_text(json.dumps({"noise": {"observation_sigma": [0.01, -1, 0.01]}}))
    with pytest.raises(ValueError, match=r"noise.observation_sigma\[1\]: must be positive"):
        Settings(noise_file=str(out))
    out.write_text("{not json")
    with pytest.raises(ValueError, match="line 1: not JSON"):
        Settings(noise_file=str(out))


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cobra_ppm", "calibrate", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_calibrate_command_prints_json_and_writes_the_noise_file(tmp_path):
    pairs = tmp_path / "pairs.csv"
    made = run_cli("simulate", "measurement", "--pairs", "200", "--out", str(pairs))
    assert made.returncode == 0, made.stderr
    out = tmp_path / "noise.json"
    done = run_cli("measurement", str(pairs), "--json", "--out", str(out))
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert len(report["mean"]) == len(report["sigma"]) == len(report["sigma_interval"]) == 3
    for (lo, hi), truth in zip(report["sigma_interval"], TABLE_I_OBSERVATION_SIGMA, strict=True):
        assert lo < truth < hi
    assert read_noise_file(out).observation_sigma == tuple(report["sigma"])
    table = run_cli("measurement", str(pairs))
    assert "sigma interval" in table.stdout and table.stdout.count("\n") >= 5
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER.replace("measured_z", "mz") + "\n")
    refused = run_cli("measurement", str(bad))
    assert refused.returncode == 2
    assert "line 1: missing column measured_z" in refused.stderr


def test_isotropic_noise_is_the_default_without_a_file():
    assert Settings().defaults().noise == Noise.isotropic(0.00469, 0.0157)
