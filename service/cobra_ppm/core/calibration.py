"""Noise calibration from paired recordings: the paper's Table I, done by a user.

A *measurement* recording pairs where each block truly was with where perception
put it (``true_x, true_y, true_z, measured_x, measured_y, measured_z``, metres); a
*placement* recording pairs the commanded placement with the achieved one
(``commanded_*``, ``achieved_*``). The error (measured − true, achieved −
commanded) is modelled as the service's Gaussian noise: per axis a mean and a σ,
each with a percentile-bootstrap 95 % interval, and a D'Agostino–Pearson test of
normality per axis (implemented here with numpy; it is what
``scipy.stats.normaltest`` computes).

The result is written as a *noise file*: ``{"noise": {<wire Noise fields>},
"calibration": {<kind>: <report>}}``. The server takes it with
``COBRA_NOISE_FILE`` as its default noise model; a request's own ``noise`` still
overrides it field by field. Writing the other kind into the same file keeps what
is there, so one file can hold both calibrations.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from cobra_ppm.core.types import DEFAULT_LIMITS, Limits, Noise

Kind = Literal["measurement", "placement"]
AXES = ("x", "y", "z")
# (reference prefix, observed prefix) of each kind's columns
COLUMNS: dict[str, tuple[str, str]] = {
    "measurement": ("true", "measured"),
    "placement": ("commanded", "achieved"),
}
# the wire Noise fields each kind calibrates
NOISE_FIELDS: dict[str, tuple[str, str]] = {
    "measurement": ("observation_mean", "observation_sigma"),
    "placement": ("action_mean", "action_sigma"),
}
MIN_PAIRS = 20  # the normality test's kurtosis part needs 20


class CalibrationError(ValueError):
    """A recording or a noise file that cannot be used; says where (line, column)."""

    def __init__(
        self, path: str | Path, message: str, *, line: int | None = None, column: str | None = None
    ) -> None:
        where = str(path)
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column}"
        super().__init__(f"{where}: {message}")
        self.line, self.column = line, column


def column_names(kind: Kind) -> tuple[list[str], list[str]]:
    reference, observed = COLUMNS[kind]
    return [f"{reference}_{a}" for a in AXES], [f"{observed}_{a}" for a in AXES]


def read_pairs(path: str | Path, kind: Kind) -> tuple[np.ndarray, np.ndarray]:
    """The reference and observed positions (n, 3) of a CSV recording (header line first).

    Other columns (a timestamp, a block id) are allowed and ignored.
    """
    reference_cols, observed_cols = column_names(kind)
    wanted = reference_cols + observed_cols
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise CalibrationError(path, f"cannot be read ({exc.strerror})") from exc
    except UnicodeDecodeError:
        raise CalibrationError(path, "is not a text (CSV) file") from None
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    if header is None or not any(h.strip() for h in header):
        raise CalibrationError(path, f"is empty; expected a header: {','.join(wanted)}", line=1)
    names = [h.strip() for h in header]
    missing = [c for c in wanted if c not in names]
    if missing:
        raise CalibrationError(
            path, f"missing column {missing[0]} (needs {','.join(wanted)})", line=1
        )
    index = {c: names.index(c) for c in wanted}
    rows: list[list[float]] = []
    for row in reader:
        line = reader.line_num
        if not any(cell.strip() for cell in row):
            continue  # a blank line
        if len(row) != len(names):
            raise CalibrationError(
                path, f"has {len(row)} fields; the header has {len(names)}", line=line
            )
        rows.append([_number(path, row[index[c]], line, c) for c in wanted])
    if len(rows) < MIN_PAIRS:
        raise CalibrationError(path, f"holds {len(rows)} pairs; calibration needs {MIN_PAIRS}")
    data = np.array(rows, dtype=float)
    return data[:, :3], data[:, 3:]


def _number(path: str | Path, text: str, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CalibrationError(path, f"not a number: {text!r}", line=line, column=column) from None
    if not math.isfinite(value):
        raise CalibrationError(path, f"not a finite number: {text!r}", line=line, column=column)
    return value


# ---------------------------------------------------------------------------
# statistics


@dataclass(frozen=True)
class Normality:
    statistic: float  # D'Agostino–Pearson K², chi-squared with 2 degrees of freedom
    p_value: float


def normality_test(values: np.ndarray) -> Normality:
    """D'Agostino–Pearson omnibus test (skewness and kurtosis); n ≥ 20."""
    x = np.asarray(values, dtype=float)
    n = x.size
    if n < MIN_PAIRS:
        raise ValueError(f"the normality test needs at least {MIN_PAIRS} values")
    d = x - x.mean()
    m2 = float(np.mean(d**2))
    if m2 == 0.0:
        return Normality(math.inf, 0.0)
    z_skew = _skew_z(float(np.mean(d**3)) / m2**1.5, n)
    z_kurt = _kurtosis_z(float(np.mean(d**4)) / m2**2, n)
    k2 = z_skew**2 + z_kurt**2
    return Normality(k2, math.exp(-k2 / 2))  # survival of chi-squared(2)


def _skew_z(skew: float, n: int) -> float:
    # D'Agostino (1970)
    y = skew * math.sqrt((n + 1) * (n + 3) / (6.0 * (n - 2)))
    beta2 = (
        3.0 * (n * n + 27 * n - 70) * (n + 1) * (n + 3) / ((n - 2.0) * (n + 5) * (n + 7) * (n + 9))
    )
    w2 = -1 + math.sqrt(2 * (beta2 - 1))
    delta = 1 / math.sqrt(0.5 * math.log(w2))
    alpha = math.sqrt(2.0 / (w2 - 1))
    ratio = y / alpha
    return delta * math.log(ratio + math.sqrt(ratio * ratio + 1))


def _kurtosis_z(kurtosis: float, n: int) -> float:
    # Anscombe and Glynn (1983)
    expected = 3.0 * (n - 1) / (n + 1)
    variance = 24.0 * n * (n - 2) * (n - 3) / ((n + 1.0) ** 2 * (n + 3) * (n + 5))
    x = (kurtosis - expected) / math.sqrt(variance)
    root_beta1 = (
        6.0
        * (n * n - 5 * n + 2)
        / ((n + 7.0) * (n + 9))
        * math.sqrt(6.0 * (n + 3) * (n + 5) / (n * (n - 2.0) * (n - 3)))
    )
    a = 6 + 8 / root_beta1 * (2 / root_beta1 + math.sqrt(1 + 4 / root_beta1**2))
    term1 = 1 - 2 / (9 * a)
    denominator = 1 + x * math.sqrt(2 / (a - 4))
    if denominator == 0:
        return math.inf
    term2 = math.copysign(abs((1 - 2 / a) / denominator) ** (1 / 3), denominator)
    return (term1 - term2) / math.sqrt(2 / (9 * a))


def calibrate(
    errors: np.ndarray, *, resamples: int = 2000, seed: int = 0, level: float = 0.95
) -> dict[str, Any]:
    """Per-axis mean and σ (n − 1) of ``errors`` (n, 3), bootstrap intervals, normality."""
    e = np.asarray(errors, dtype=float)
    rng = np.random.default_rng(seed)
    draws = e[rng.integers(0, e.shape[0], size=(resamples, e.shape[0]))]  # (R, n, 3)
    tail = 100 * (1 - level) / 2
    mean_boot = draws.mean(axis=1)
    sigma_boot = draws.std(axis=1, ddof=1)
    tests = [normality_test(e[:, a]) for a in range(3)]

    def intervals(boot: np.ndarray) -> list[list[float]]:
        lo, hi = np.percentile(boot, [tail, 100 - tail], axis=0)
        return [[float(lo[a]), float(hi[a])] for a in range(3)]

    return {
        "pairs": int(e.shape[0]),
        "mean": [float(v) for v in e.mean(axis=0)],
        "sigma": [float(v) for v in e.std(axis=0, ddof=1)],
        "mean_interval": intervals(mean_boot),
        "sigma_interval": intervals(sigma_boot),
        "interval_level": level,
        "bootstrap_resamples": resamples,
        "normality": [
            {"axis": a, "test": "dagostino-pearson", "k2": t.statistic, "p_value": t.p_value}
            for a, t in zip(AXES, tests, strict=True)
        ],
        "units": "m",
    }


def calibrate_file(
    path: str | Path, kind: Kind, *, resamples: int = 2000, seed: int = 0
) -> dict[str, Any]:
    reference, observed = read_pairs(path, kind)
    report = calibrate(observed - reference, resamples=resamples, seed=seed)
    return {"kind": kind, "source": str(path), **report}


# ---------------------------------------------------------------------------
# the noise file


def write_noise_file(path: str | Path, report: Mapping[str, Any]) -> dict[str, Any]:
    """Write (or update) the noise file with one calibration; returns the whole document."""
    target = Path(path)
    document: dict[str, Any] = {"noise": {}, "calibration": {}}
    if target.exists():
        document = _load(target)
        document.setdefault("noise", {})
        document.setdefault("calibration", {})
    mean_field, sigma_field = NOISE_FIELDS[report["kind"]]
    document["noise"][mean_field] = list(report["mean"])
    document["noise"][sigma_field] = list(report["sigma"])
    document["calibration"][report["kind"]] = dict(report)
    target.write_text(json.dumps(document, indent=1) + "\n")
    return document


def _load(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text()
    except OSError as exc:
        raise CalibrationError(path, f"cannot be read ({exc.strerror})") from exc
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationError(path, f"not JSON ({exc.msg})", line=exc.lineno) from None
    if not isinstance(document, dict) or not isinstance(document.get("noise", {}), dict):
        raise CalibrationError(path, 'must be an object {"noise": {...}, "calibration": {...}}')
    return document


def read_noise_file(
    path: str | Path, base: Noise | None = None, limits: Limits = DEFAULT_LIMITS
) -> Noise:
    """The noise model of a noise file: its ``noise`` fields over ``base``, validated."""
    from cobra_ppm.errors import InvalidInput

    document = _load(Path(path))
    try:
        return Noise.from_dict(document.get("noise") or {}, "noise", limits, base or Noise())
    except InvalidInput as exc:
        raise CalibrationError(path, str(exc)) from None
