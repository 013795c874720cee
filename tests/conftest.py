import contextlib
import os

import pytest

from boidlab.core import backend

os.environ.setdefault("MPLBACKEND", "Agg")


def assert_same_learning(batched, alone):
    """A learner trained in a batch of seeds against the same seed trained alone: the
    same weights, updates, rewards and TD errors, to the bit."""
    import numpy as np

    np.testing.assert_array_equal(batched.policy.weights_, alone.policy.weights_)
    assert batched.policy.n_updates_ == alone.policy.n_updates_
    np.testing.assert_array_equal(batched.episode_rewards, alone.episode_rewards)
    np.testing.assert_array_equal(batched.episode_td_errors, alone.episode_td_errors)


@pytest.fixture
def reference_path():
    """A function that switches the compiled fast path off (the NumPy reference runs,
    :func:`boidlab.core.backend.use_reference`) until the test ends."""
    with contextlib.ExitStack() as stack:
        yield lambda: stack.enter_context(backend.use_reference())
