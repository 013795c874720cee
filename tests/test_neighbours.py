"""The neighbour module gives the same answers as a brute-force check, by either method."""

import os

import numpy as np
import pytest

from boidlab.core import backend, neighbours
from boidlab.core.neighbours import nearest_others, pairs_within


def brute_pairs(p, r):
    out = []
    for i in range(len(p)):
        for j in range(i + 1, len(p)):
            d = np.hypot(*(p[i] - p[j]))
            if d < r:
                out.append((i, j))
    return out


@pytest.mark.parametrize("n", [2, 16, 100, 500])
@pytest.mark.parametrize("method", ["brute", "tree", "grid"])
def test_pairs_match_brute_force(n, method):
    rng = np.random.default_rng(n)
    p = rng.uniform(0, 5 * np.sqrt(n) * 10, (n, 2))
    i, j, d = pairs_within(p, 30.0, method=method)
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == brute_pairs(p, 30.0)
    np.testing.assert_allclose(d, np.linalg.norm(p[i] - p[j], axis=1))


@pytest.mark.parametrize("n", [3, 40, 300])
def test_nearest_others_agree_between_methods_and_skip_self(n):
    rng = np.random.default_rng(7 + n)
    points = rng.uniform(0, 200, (n, 2))
    askers = np.arange(0, n, 2)
    queries = points[askers, None, :] + rng.normal(0, 3, (askers.size, 91, 2))
    db, ib = nearest_others(queries, points, askers, k=2, radius=30.0, method="brute")
    for method in ("tree", "grid"):
        dt, it = nearest_others(queries, points, askers, k=2, radius=30.0, method=method)
        np.testing.assert_allclose(db, dt)
        np.testing.assert_array_equal(ib, it)
    assert db.shape == (askers.size, 91, 2)
    assert not np.any(ib == askers[:, None, None])
    finite = np.isfinite(db)
    assert np.all(db[finite] < 30.0) and np.all(ib[~finite] == -1)
    assert np.all(db[..., 0] <= db[..., 1])


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402

RADIUS = 30.0
# Coordinates on a lattice of multiples of a tenth of the radius, so that birds
# land exactly on cell borders and exactly at the radius from each other.
lattice = st.integers(min_value=-40, max_value=40).map(lambda v: v * RADIUS / 10)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 60), st.just(2)), elements=lattice))
def test_grid_never_misses_a_pair_even_on_cell_borders(points):
    i, j, _ = pairs_within(points, RADIUS, method="grid")
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == brute_pairs(points, RADIUS)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(3, 40), st.just(2)), elements=lattice))
def test_grid_nearest_matches_brute_force_on_borders(points):
    n = points.shape[0]
    askers = np.arange(n)
    db, _ = nearest_others(points, points, askers, k=2, radius=RADIUS, method="brute")
    dg, ig = nearest_others(points, points, askers, k=2, radius=RADIUS, method="grid")
    np.testing.assert_allclose(dg, db)
    assert not np.any(ig == askers[:, None])


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(2, 40), st.just(2)), elements=lattice),
    st.integers(0, 3),
)
def test_counts_within_the_radius_agree_with_all_pairs_on_borders(points, moved):
    """The compiled count, the all-pairs count and the k-d tree's, birds on cell borders
    and exactly at the radius from each other; some queries off the birds' own places."""
    from boidlab.core import cells

    n = points.shape[0]
    askers = np.arange(n)[::2]
    queries = points[askers] + moved * RADIUS / 10
    d = np.linalg.norm(queries[:, None, :] - points[None, :, :], axis=-1)
    d[np.arange(askers.size), askers] = np.inf
    expected = (d < RADIUS).sum(axis=1)
    np.testing.assert_array_equal(
        cells.grid_count_within(queries, points, askers, RADIUS), expected
    )
    np.testing.assert_array_equal(
        neighbours.count_within(queries, points, askers, RADIUS), expected
    )
    with backend.use_reference():  # no kernels: all pairs or the k-d tree
        counted = neighbours.count_within(queries, points, askers, RADIUS)
    np.testing.assert_array_equal(counted, expected)


def test_a_flock_of_65536_finds_its_pairs_without_an_n_by_n_array():
    import tracemalloc

    rng = np.random.default_rng(1)
    n = 65536
    points = rng.uniform(0, np.sqrt(n * 283.0), (n, 2))  # about 10 birds within 30 units
    pairs_within(points[:100], RADIUS)  # compile outside the measurement
    tracemalloc.start()
    i, _, _ = pairs_within(points, RADIUS)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert i.size > 100_000
    assert peak < 1e9 and peak < n * n  # an N x N bool array alone would be 4.3 GB


STEP_65536 = """
import numpy as np
from boidlab.bench import uniform_flock, WORLD
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.policies import LinearQPolicy
from boidlab.policies.flock_rules import FlockRulesPolicy


def run(n):
    state = uniform_flock(n, np.random.default_rng(0))
    rules = FlockRulesPolicy()
    for _ in range(3):
        state = rules.step(state, WORLD)
    q = LinearQPolicy(get_feature_set("flock-v1"), [-38.0, -28.0, -5.0, 1.0], learning=True)
    birds = np.arange(1, state.n)
    for _ in range(2):
        q.act(Snapshot.of(state, WORLD), birds, np.random.default_rng(0))
        q.observe(np.zeros(birds.size))
    assert np.isfinite(state.positions).all() and q.n_updates_ == birds.size


run(300)  # compile (or load) every kernel first: the compiler's memory is not the flock's
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")  # reset the peak resident memory (VmHWM)
run(65536)
with open("/proc/self/status") as fh:
    print([line.split()[1] for line in fh if line.startswith("VmHWM")][0])
"""


def test_a_flock_of_65536_steps_and_learns_in_under_a_gigabyte():
    """Reynolds steps and Q-learning steps (features of all 91 actions, choice, TD
    update) of 65536 birds, in a fresh process: its peak memory stays under 1 GB (an
    N x N float array alone would be 34 GB, the (M, 91, 4) features 190 MB)."""
    import subprocess
    import sys

    if not os.access("/proc/self/clear_refs", os.W_OK):
        pytest.skip("needs Linux's /proc/self/clear_refs to reset the peak memory")
    out = subprocess.run(
        [sys.executable, "-c", STEP_65536], capture_output=True, text=True, check=True
    )
    peak_kib = int(out.stdout.split()[-1])
    assert peak_kib * 1024 < 1e9


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--sizes", "1"], "--sizes"),
        (["--seconds", "0"], "--seconds"),
        (["--worlds", "-1"], "--worlds"),
    ],
)
def test_bench_refuses_bad_options_in_one_sentence(argv, word, tmp_path, capsys):
    from boidlab.bench import main as bench

    out = tmp_path / "b.json"
    assert bench([*argv, "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert word in err and err.count("\n") == 1
    assert not out.exists()


def test_bench_checks_its_targets():
    from boidlab.bench import check_targets, flat_cost

    rows = [
        {"n": 4096, "layout": "uniform", "method": "fast", "rules_rate": 4e6, "q_rate": 1.2e6},
        {"n": 4096, "layout": "clustered", "method": "fast", "rules_rate": 3e6, "q_rate": 2e5},
        {"n": 65536, "layout": "uniform", "method": "fast", "rules_rate": 1e6, "q_rate": 1e6},
    ]
    batch = [{"worlds": 4096, "n": 16, "method": "fast", "rules_rate": 2e7}]
    peers = [{"peer": "mesa", "n": 4096, "rules_rate": 1e4}]
    assert flat_cost(rows) == {"small": 4096, "large": 65536, "rules": 4.0, "q": 1.2}
    met = {
        t["target"].split(" >=")[0].split(" <=")[0]: t["met"]
        for t in check_targets(rows, batch, peers, 16)
    }
    assert met == {
        "Reynolds agent-steps/s at 65536 uniform": False,
        "Reynolds agent-steps/s, 4096 worlds of 16": True,
        "Q-learning decisions/s at 4096 uniform": True,
        "Reynolds at 4096 against Mesa": False,
        "Q-learning decisions/s at 4096 clustered": False,
        "Reynolds cost per agent-step, 65536 against 4096": False,
        "Q-learning cost per agent-step, 65536 against 4096": True,
    }


def test_a_bench_figure_is_the_best_of_its_runs():
    """A step slowed down in the first run only: the figure is the later runs' rate."""
    import time

    from boidlab.bench import REPEATS, _timed

    calls = []

    def step():
        calls.append(None)
        time.sleep(0.01 if len(calls) <= 3 else 0.001)  # warm-up and the first run: slow

    count, elapsed = _timed(step, 0.06)
    assert count >= 2 and count / elapsed > 300  # not the first run's ~100 steps a second
    assert len(calls) >= 1 + 2 * REPEATS


def test_bench_prints_and_writes_figures(tmp_path, capsys):
    import json

    from boidlab.bench import main as bench

    out = tmp_path / "bench.json"
    argv = ["--sizes", "16", "--seconds", "0.02", "--cluster-limit", "16", "--json", str(out)]
    assert bench([*argv, "--worlds", "8", "--world-size", "5"]) == 0
    data = json.loads(out.read_text())
    rows = data["rows"]
    assert [(b["worlds"], b["n"], b["method"]) for b in data["batch"]] == [
        (8, 5, "reference"),
        (8, 5, "fast"),
    ]
    assert {(r["layout"], r["method"]) for r in rows} == {
        ("uniform", "reference"),
        ("uniform", "fast"),
        ("clustered", "reference"),
        ("clustered", "fast"),
    }
    assert all(r["rules_rate"] > 0 and r["q_rate"] > 0 for r in rows)
    assert "agent-steps/s" in capsys.readouterr().out


def test_bench_writes_into_runs_unless_told(tmp_path, monkeypatch):
    """By default the figures go into the run folder, never beside the code."""
    from boidlab.bench import main as bench

    monkeypatch.chdir(tmp_path)
    assert (
        bench(["--sizes", "8", "--seconds", "0.02", "--cluster-limit", "0", "--worlds", "0"]) == 0
    )
    written = list(tmp_path.rglob("*.json"))
    assert [p.parent.name for p in written] == ["runs"], written
    assert written[0].name.startswith("bench-")


def test_bench_times_mesa_as_a_peer(tmp_path, capsys):
    pytest.importorskip("mesa")
    from boidlab.bench import main as bench

    argv = ["--sizes", "64", "--seconds", "0.02", "--cluster-limit", "0", "--worlds", "0"]
    assert bench([*argv, "--peers", "--json", str(tmp_path / "b.json")]) == 0
    assert "boid flockers, 64 birds" in capsys.readouterr().out
