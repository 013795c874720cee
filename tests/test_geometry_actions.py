"""Headings follow the paper's compass; the 91 actions are the paper's grid."""

import numpy as np
import pytest

from boidlab.core import actions
from boidlab.core.geometry import heading_vectors, signed_turn, vector_headings
from boidlab.core.world import integrate, make_state


def test_compass_directions():
    v = heading_vectors([0, 90, 180, 270])
    np.testing.assert_allclose(v, [[0, -1], [1, 0], [0, 1], [-1, 0]], atol=1e-12)
    np.testing.assert_allclose(vector_headings(v), [0, 90, 180, 270], atol=1e-9)


def test_signed_turn_takes_the_short_way():
    assert signed_turn(350, 10) == pytest.approx(20)
    assert signed_turn(10, 350) == pytest.approx(-20)
    assert signed_turn(0, 90) == pytest.approx(90)


def test_91_actions_cover_the_grid():
    assert actions.N_ACTIONS == 91
    pairs = set(
        zip(actions.ACTION_TURNS.tolist(), actions.ACTION_SPEED_CHANGES.tolist(), strict=True)
    )
    assert len(pairs) == 91
    assert (45.0, 0.3) in pairs and (-45.0, -0.3) in pairs and (0.0, 0.0) in pairs
    assert actions.decode(actions.action_index(-20, 0.1)) == (-20.0, 0.1)


def test_integrate_clamps_speed_and_moves_everyone_at_once():
    s = make_state([[0, 0], [10, 10]], [90, 0], [2.9, 0.1], [0, 1])
    after = integrate(s, [0, 10], [0.3, -0.3], max_speed=3.0)
    np.testing.assert_allclose(after.speeds, [3.0, 0.0])
    np.testing.assert_allclose(after.positions, [[3, 0], [10, 10]], atol=1e-12)
    np.testing.assert_allclose(after.headings, [90, 10])
    np.testing.assert_allclose(s.positions, [[0, 0], [10, 10]])  # input untouched


def test_nearest_actions_round_each_control_to_the_nearest_turn_and_speed_change():
    turns = np.array([-50.0, -1.0, 1.0, 3.4, 3.6, 44.0, 0.0])
    speeds = np.array([-1.0, 0.02, 0.14, 0.16, 0.26, 9.0, 0.0])
    got = actions.nearest_actions(turns, speeds)
    t, s = actions.decode(got)
    np.testing.assert_array_equal(t, [-45.0, -2.0, 0.0, 2.0, 5.0, 45.0, 0.0])  # ties: the lower
    np.testing.assert_allclose(s, [-0.3, 0.0, 0.1, 0.2, 0.3, 0.3, 0.0])
    assert got[-1] == actions.action_index(0.0, 0.0)
    assert actions.nearest_actions(turns.reshape(7, 1), speeds.reshape(7, 1)).shape == (7, 1)
