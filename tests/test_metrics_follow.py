"""Follow metrics on hand-built configurations with known answers."""

import numpy as np
import pytest

from boidlab.core.angles import (
    circular_heading_difference,
    fold_heading,
    paper_heading_difference,
)
from boidlab.metrics.follow import FollowMetricsConfig, follow_step_metrics, summarize_follow


def test_equation_3_folds_by_reflection():
    np.testing.assert_allclose(
        fold_heading([0, 90, 179, 180, 270, 350, 360]), [0, 90, 179, 180, 90, 10, 0]
    )


def test_headings_10_and_350_differ_by_20_on_the_circle():
    assert circular_heading_difference(10, 350) == pytest.approx(20)
    assert circular_heading_difference(350, 10) == pytest.approx(20)
    # The paper's folded measure also gives 20 here, but 0 for east against west.
    assert paper_heading_difference(10, 350) == pytest.approx(0)
    assert paper_heading_difference(90, 270) == pytest.approx(0)
    assert circular_heading_difference(90, 270) == pytest.approx(180)


def step(before, after, fh=0.0, lh=0.0):
    return {
        k: float(v[0])
        for k, v in follow_step_metrics(
            np.array([before]), np.array([after]), np.array([fh]), lh
        ).items()
    }


def test_distance_35_is_an_ideal_step_and_no_crash():
    m = step(36.0, 35.0)
    assert m["ideal_distance"] == 1 and m["crashes"] == 0 and m["good_follows"] == 1


def test_crash_and_band_edges():
    assert step(30, 27.9)["crashes"] == 1
    assert step(30, 27.9)["ideal_distance"] == 0
    assert step(30, 28.0)["ideal_distance"] == 1 and step(30, 28.0)["crashes"] == 0
    assert step(30, 40.0)["ideal_distance"] == 1
    assert step(30, 40.1)["ideal_distance"] == 0


def test_good_follow_needs_a_strictly_closer_step():
    assert step(35, 35)["good_follows"] == 0
    assert step(35, 36)["good_follows"] == 0


def test_alignment_uses_equation_8():
    m = step(50, 50, fh=270.0, lh=80.0)
    assert m["alignment"] == pytest.approx(10.0)  # fold(270) = 90
    assert m["alignment_circular"] == pytest.approx(170.0)


def test_run_summary_sums_counts_and_averages_angles():
    per_step = {
        "good_follows": np.array([1, 0, 1.0]),
        "ideal_distance": np.array([1, 1, 0.0]),
        "crashes": np.array([0, 0, 1.0]),
        "alignment": np.array([10, 20, 30.0]),
        "alignment_circular": np.array([0, 0, 90.0]),
    }
    assert summarize_follow(per_step) == {
        "good_follows": 2.0,
        "ideal_distance": 2.0,
        "crashes": 1.0,
        "alignment": 20.0,
        "alignment_circular": 30.0,
    }


def test_metric_config_rejects_an_inverted_band():
    with pytest.raises(ValueError, match="ideal_max"):
        FollowMetricsConfig(ideal_min=40, ideal_max=30)
