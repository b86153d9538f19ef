"""Task-1 metrics on hand-made inputs whose answers are known."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cobra_ppm.evaluation.scores import (
    at_threshold,
    average_precision,
    brier_score,
    pr_curve,
    reliability_curve,
    roc_auc,
    roc_curve,
    stability_report,
    youden_threshold,
)

LABELS = np.array([1, 1, 1, 0, 0, 0])


def test_auc_of_a_perfect_ranking_is_one() -> None:
    assert roc_auc(LABELS, np.array([0.9, 0.8, 0.7, 0.3, 0.2, 0.1])) == 1.0


def test_auc_of_a_reversed_ranking_is_zero() -> None:
    assert roc_auc(LABELS, np.array([0.1, 0.2, 0.3, 0.7, 0.8, 0.9])) == 0.0


def test_auc_counts_ties_as_half_and_equals_mann_whitney() -> None:
    # pairs (pos, neg): 9; pos 0.6 vs neg 0.6 ties (1/2); pos 0.4 loses to neg 0.6, 0.5
    scores = np.array([0.9, 0.6, 0.4, 0.6, 0.5, 0.1])
    assert roc_auc(LABELS, scores) == pytest.approx((9 - 2 - 0.5) / 9)
    assert roc_auc(LABELS, np.full(6, 0.5)) == pytest.approx(0.5)


def test_youden_threshold_of_a_known_curve() -> None:
    # J = TPR - FPR is 2/3 at 0.7 (2/3 - 0) and at 0.4 (1 - 1/3): the safer 0.7 wins
    scores = np.array([0.9, 0.7, 0.4, 0.5, 0.2, 0.1])
    roc = roc_curve(LABELS, scores)
    assert roc.x.tolist() == pytest.approx([0, 0, 0, 1 / 3, 1 / 3, 2 / 3, 1])
    assert roc.y.tolist() == pytest.approx([0, 1 / 3, 2 / 3, 2 / 3, 1, 1, 1])
    assert youden_threshold(roc) == 0.7
    # J along the curve: 1/3 at 0.9, 0 at 0.7, 1/3 at 0.6, 2/3 at 0.5 (the one maximum)
    scores = np.array([0.9, 0.6, 0.5, 0.7, 0.2, 0.1])
    assert youden_threshold(roc_curve(LABELS, scores)) == 0.5


def test_metrics_at_a_threshold_from_confusion_counts() -> None:
    scores = np.array([0.9, 0.7, 0.4, 0.5, 0.2, 0.1])
    m = at_threshold(LABELS, scores, 0.45)
    assert (m.tp, m.fp, m.tn, m.fn) == (2, 1, 2, 1)
    assert m.accuracy == pytest.approx(4 / 6)
    assert m.precision == pytest.approx(2 / 3)
    assert m.recall == pytest.approx(2 / 3)
    assert m.f1 == pytest.approx(2 / 3)


def test_brier_score_of_known_inputs() -> None:
    assert brier_score(np.array([1, 0]), np.array([1.0, 0.0])) == 0.0
    assert brier_score(np.array([1, 0]), np.array([0.0, 1.0])) == 1.0
    assert brier_score(np.array([1, 0, 1, 0]), np.array([0.8, 0.4, 0.5, 0.0])) == (
        pytest.approx((0.04 + 0.16 + 0.25 + 0.0) / 4)
    )


def test_pr_curve_and_average_precision() -> None:
    scores = np.array([0.9, 0.7, 0.4, 0.5, 0.2, 0.1])
    pr = pr_curve(LABELS, scores)
    assert pr.x.tolist() == pytest.approx([1 / 3, 2 / 3, 2 / 3, 1, 1, 1])
    assert pr.y.tolist() == pytest.approx([1, 1, 2 / 3, 3 / 4, 3 / 5, 1 / 2])
    assert average_precision(LABELS, scores) == pytest.approx(2 / 3 + 1 / 3 * 3 / 4)


def test_reliability_curve_bins_and_calibration_error() -> None:
    probabilities = np.array([0.05, 0.15, 0.95, 1.0, 0.92])
    labels = np.array([0, 1, 1, 1, 0])
    curve = reliability_curve(labels, probabilities, bins=10)
    assert curve.counts.tolist() == [1, 1, 0, 0, 0, 0, 0, 0, 0, 3]
    assert curve.observed[9] == pytest.approx(2 / 3)
    assert curve.mean_predicted[9] == pytest.approx((0.95 + 1.0 + 0.92) / 3)
    assert np.isnan(curve.observed[4])
    expected = (0.05 + 0.85 + 3 * abs(2.87 / 3 - 2 / 3)) / 5
    assert curve.expected_calibration_error() == pytest.approx(expected)


def test_report_is_json_serialisable_and_uses_the_youden_threshold() -> None:
    scores = np.array([0.9, 0.7, 0.4, 0.5, 0.2, 0.1])
    report = stability_report(LABELS, scores)
    text = json.dumps(report, allow_nan=False)
    assert json.loads(text)["youden"]["threshold"] == 0.7
    assert report["auc"] == pytest.approx(8 / 9)
