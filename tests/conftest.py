import contextlib
import os
import subprocess
import sys
from pathlib import Path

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
def figures(monkeypatch):
    """Every matplotlib figure boidlab saves during the test, kept open (title -> the
    figure's file name) for :func:`assert_readable` to look at."""
    import matplotlib.pyplot as plt

    import boidlab.viz.collective as collective
    import boidlab.viz.plots as plots

    kept: dict[str, object] = {}

    def keep(fig, path):
        import numpy as np
        from PIL import Image

        fig.canvas.draw()  # one draw: it lays the figure out for assert_readable...
        kept[os.path.basename(str(path))] = fig
        with plots.atomic_path(path) as tmp:  # ...and gives the pixels of the file
            Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).save(tmp, format="PNG")

    monkeypatch.setattr(plots, "_save", keep)
    monkeypatch.setattr(collective, "_save", keep)
    yield kept
    for fig in kept.values():
        plt.close(fig)


def assert_readable(name, fig):
    """A figure a reader can use: every panel with data has both axis labels (its
    column's, its row's, as a grid of panels labels its outer edges), and no legend
    sits over a panel's data (each lies outside every axes, or in an empty one)."""
    renderer = fig.canvas.get_renderer()
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    boxes = [ax.get_window_extent(renderer) for ax in panels]

    def near(a, b):
        return abs(a - b) < 1e-3

    for ax in panels:
        if ax.lines or ax.collections or ax.patches or ax.images:
            here = ax.get_position()
            column = [o for o in panels if near(o.get_position().x0, here.x0)]
            row = [o for o in panels if near(o.get_position().y0, here.y0)]
            assert any(o.get_xlabel() for o in column), f"{name}: a panel lacks its x label"
            assert any(o.get_ylabel() for o in row), f"{name}: a panel lacks its y label"
        legend = ax.get_legend()
        if legend is not None:
            box = legend.get_window_extent(renderer)
            for other in boxes:
                overlap = box.intersection(box, other)
                area = 0.0 if overlap is None else overlap.width * overlap.height
                assert area < 0.05 * box.width * box.height, f"{name}: a legend covers a panel"


@pytest.fixture
def tiny_follow_reproduction(monkeypatch):
    """``reproduce follow`` at a tiny scale (2 episodes of 50 steps, 100 evaluation
    steps: seconds, not minutes) until the test ends; the scale is returned."""
    from boidlab.reports import follow

    small = follow.FollowScale(episodes=2, steps=50, eval_steps=100)
    monkeypatch.setattr(follow, "DEFAULT_SCALE", small)
    return small


@pytest.fixture
def reference_path():
    """A function that switches the compiled fast path off (the NumPy reference runs,
    :func:`boidlab.core.backend.use_reference`) until the test ends."""
    with contextlib.ExitStack() as stack:
        yield lambda: stack.enter_context(backend.use_reference())


_WARMER: list[subprocess.Popen[bytes]] = []


def pytest_sessionstart(session):
    """Compile the flock kernels before any test runs: on a cold numba cache (a fresh
    clone, as in CI) that takes about a minute, which would otherwise be charged to
    whichever test first flies a flock. With a second core, a process of its own
    (``tests/warm_kernels.py``) meanwhile compiles the other kernels, in the order the
    test files need them, into the same disk cache, where the tests load them."""
    import numpy as np

    from boidlab.features import get_feature_set
    from boidlab.policies import LinearQPolicy
    from boidlab.policies.flock_rules import FlockRulesPolicy
    from boidlab.tasks.flock import FlockConfig, evaluate_flock, evaluate_seeds

    warm = Path(__file__).with_name("warm_kernels.py")
    if (os.cpu_count() or 1) >= 2:
        _WARMER.append(
            subprocess.Popen(
                [sys.executable, str(warm)],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
    policy = LinearQPolicy(get_feature_set("flock-v1"), np.array([-38.0, -28.0, -5.0, 1.0]))
    evaluate_flock(FlockConfig(), policy, 16, 0, 3)
    rules = FlockRulesPolicy(FlockConfig().rules)
    evaluate_seeds(FlockConfig(), [rules, rules], 16, [0, 1], 3)  # the batched Reynolds step
    if not _WARMER:
        evaluate_seeds(FlockConfig(), [policy, policy], 16, [0, 1], 3)


def pytest_sessionfinish(session, exitstatus):
    """Stop the compiling process if it is still at work."""
    for warmer in _WARMER:
        warmer.kill()
        warmer.wait()
