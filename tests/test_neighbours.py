"""The neighbour module gives the same answers as a brute-force check, by either method."""

import numpy as np
import pytest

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
@pytest.mark.parametrize("method", ["brute", "tree"])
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
    dt, it = nearest_others(queries, points, askers, k=2, radius=30.0, method="tree")
    np.testing.assert_allclose(db, dt)
    np.testing.assert_array_equal(ib, it)
    assert db.shape == (askers.size, 91, 2)
    assert not np.any(ib == askers[:, None, None])
    finite = np.isfinite(db)
    assert np.all(db[finite] < 30.0) and np.all(ib[~finite] == -1)
    assert np.all(db[..., 0] <= db[..., 1])
