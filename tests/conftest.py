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


def pytest_sessionstart(session):
    """Compile the flock kernels once, before any test runs: on a cold numba cache (a
    fresh clone, as in CI) that takes about half a minute, which would otherwise be
    charged to whichever test first flies a learned flock. Nothing is compiled twice:
    the kernels are cached on disk, and later tests load them."""
    import numpy as np

    from boidlab.features import get_feature_set
    from boidlab.policies import LinearQPolicy
    from boidlab.tasks.flock import FlockConfig, evaluate_flock, evaluate_seeds

    policy = LinearQPolicy(get_feature_set("flock-v1"), np.array([-38.0, -28.0, -5.0, 1.0]))
    evaluate_flock(FlockConfig(), policy, 16, 0, 3)
    evaluate_seeds(FlockConfig(), [policy, policy], 16, [0, 1], 3)
