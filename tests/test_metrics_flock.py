"""Flock metrics on hand-built flocks with known answers."""

import numpy as np
import pytest

from boidlab.core import backend
from boidlab.metrics import flock as fm


def test_cohesion_on_a_square():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2.0]])
    assert fm.cohesion(square) == pytest.approx(np.sqrt(2))


def test_a_line_with_equal_headings():
    line = np.column_stack([np.arange(10) * 40.0, np.zeros(10)])
    headings = np.full(10, 123.0)
    assert fm.polarization(headings) == pytest.approx(1.0)
    assert fm.alignment(headings) == pytest.approx(0.0)
    assert fm.alignment_circular(headings) == pytest.approx(0.0, abs=1e-9)
    assert fm.groups(line, 60.0) == 1
    assert fm.separation(line, 30.0) == 0
    assert fm.nearest_neighbour(line) == pytest.approx(40.0)


def test_two_far_clusters_are_two_groups():
    rng = np.random.default_rng(0)
    a = rng.normal(0, 5, (8, 2))
    b = rng.normal(0, 5, (8, 2)) + np.array([500.0, 0.0])
    assert fm.groups(np.vstack([a, b]), 60.0) == 2


def test_separation_counts_unordered_pairs():
    p = np.array([[0, 0], [10, 0], [20, 0], [100, 100.0]])
    # (0,1) 10, (0,2) 20, (1,2) 10 are all inside 30: three pairs.
    assert fm.separation(p, 30.0) == 3


def test_opposite_headings():
    h = np.array([0.0, 180.0])
    assert fm.polarization(h) == pytest.approx(0.0, abs=1e-12)
    # Equation (2): mean heading 90, fold(90)=90; folds of 0 and 180 are 0 and 180.
    assert fm.alignment(h) == pytest.approx(90.0)


def test_alignment_folds_east_onto_west():
    h = np.array([90.0, 270.0])
    assert fm.alignment(h) == pytest.approx(90.0)  # mean 180 folds to 180; folds 90, 90
    assert fm.alignment_circular(np.array([10.0, 350.0])) == pytest.approx(10.0)


def test_leader_distance_and_step_metrics():
    p = np.array([[0, 0], [30, 40.0], [0, 10.0]])
    is_leader = np.array([True, False, False])
    assert fm.leader_distance(p, is_leader) == pytest.approx(30.0)
    m = fm.flock_step_metrics(p, np.array([0.0, 0.0, 0.0]), is_leader)
    assert set(m) == set(fm.FLOCK_METRICS)
    assert m["separation"] == 1 and m["groups"] == 1 and m["polarization"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "n, spread, clusters",
    [
        (2, 50.0, 1),
        (16, 200.0, 1),
        (64, 300.0, 1),  # the largest flock whose pairs are all visited
        (65, 300.0, 1),  # the smallest through the cell grid
        (300, 900.0, 6),
        (400, 2e4, 1),  # lone birds: their nearest by looking at every other bird
        (1500, 1e5, 1),  # so many lone birds that a k-d tree finds their nearest
    ],
)
def test_compiled_metrics_match_the_reference(n, spread, clusters):
    from boidlab.metrics.flock import flock_step_metrics

    rng = np.random.default_rng(n)
    centres = rng.uniform(0, 3000, (clusters, 2))
    positions = centres[rng.integers(0, clusters, n)] + rng.uniform(0, spread, (n, 2))
    positions[-1] = positions[0] + [60.0, 0.0]  # exactly the group radius: not linked
    positions[-2] = positions[1] + [0.0, 30.0]  # exactly the crash radius: no crash
    headings = rng.uniform(-720, 720, n)
    leader = np.arange(n) == 0
    fast = flock_step_metrics(positions, headings, leader)
    with backend.use_reference():
        reference = flock_step_metrics(positions, headings, leader)
    assert fast["groups"] == reference["groups"] and fast["separation"] == reference["separation"]
    for name, value in reference.items():
        assert fast[name] == pytest.approx(value, abs=1e-9)


def test_metrics_fall_back_to_numpy_without_the_kernels(monkeypatch):
    from boidlab.core import compiled
    from boidlab.metrics import kernels

    def broken(*args):
        raise RuntimeError("no compiler")

    compiled.forget("metrics")
    monkeypatch.setattr(kernels, "flock_metrics", broken)
    p = np.array([[0, 0], [30, 40.0], [0, 10.0]])
    is_leader = np.array([True, False, False])
    try:
        with pytest.warns(RuntimeWarning, match="falls back to NumPy for the flock metrics"):
            m = fm.flock_step_metrics(p, np.zeros(3), is_leader)
        assert m == fm.flock_step_metrics_reference(p, np.zeros(3), is_leader)
    finally:
        compiled.forget("metrics")


def test_docs_metrics_is_the_catalog_and_every_table_reads_it():
    """docs/metrics.md is generated from the catalog; each task's metric table and its
    directions are the catalog's."""
    from pathlib import Path

    from boidlab.metrics import catalog
    from boidlab.metrics.flock import FLOCK_METRICS, HIGHER_IS_BETTER
    from boidlab.tasks.split import SPLIT_METRICS

    page = Path(__file__).resolve().parents[1] / "docs" / "metrics.md"
    assert page.read_text(encoding="utf-8") == catalog.markdown()
    assert list(FLOCK_METRICS) == list(catalog.FLOCK)
    assert HIGHER_IS_BETTER["polarization"] and not HIGHER_IS_BETTER["separation"]
    assert (
        "lower is better" in FLOCK_METRICS["cohesion"]
        and "world units" in FLOCK_METRICS["cohesion"]
    )
    assert list(SPLIT_METRICS) == list(catalog.SPLIT)
    assert catalog.label("separation", catalog.FLOCK) == "separation ↓"
    assert catalog.label("polarization", catalog.FLOCK) == "polarization ↑"
    assert catalog.label("nearest_neighbour", catalog.FLOCK) == "nearest_neighbour"
