"""Episodes of many seeds at once, as one batch of worlds: training and evaluation.

:func:`train_follow_seeds` (the follower), :func:`train_flock_seeds` (the flocking
curriculum: the follower, the trio, the crowd stage; in the obstacle course too),
:func:`train_noisy_seeds` and :func:`train_noisy_runs` (the curriculum under sensor
noise, one model or a mix of them in one batch) and
:func:`train_maze_seeds` (the maze follower) fly the episodes of B seeds in
lockstep: world ``w`` is seed ``w``'s episode, its birds' arrays stacked (B, N,
...). Each step every world draws from its own streams, world by world and in the
order its episode alone draws (the leader's turn, each team's explorers, each
sensor's noise); everything else is one call for all worlds: the features, the
choices and the TD updates of every team (compiled kernels that loop over the
worlds around the per-world code, and NumPy's stacked matrix products, which
multiply world by world as the plain ones do), the move, the walls and the
rewards. So each seed learns the same weights, bit for bit, as it learns alone
(the tests hold it to that), in a fraction of the time: a step of a small world
costs mostly calls, and here B worlds share them.

:func:`fly_batch` is that episode loop for any teams (the evaluations use it
through :func:`fly_evaluation`): batched linear learners, rule-based followers in
one array call, random birds, any other policy world by world.

Training batches the linear learners on the compiled path (every feature set with a
batched form, ``FeatureSet.batched``: all that boidlab ships); anything else (the DQN,
numba missing) is trained seed by seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.world import Role
from boidlab.features import get_feature_set
from boidlab.io.memo import keep, recall
from boidlab.mazes import resolve_maze
from boidlab.policies import LinearQPolicy
from boidlab.policies.noisy import NoiseConfig, NoisyPolicy, learner_of
from boidlab.policies.qlearning import TailAverage
from boidlab.rewards import kernels as reward_kernels
from boidlab.sim.episode import Setup
from boidlab.sim.learning import check_converging
from boidlab.sim.loop import fly_batch
from boidlab.sim.seeding import Purpose, episode_stream
from boidlab.tasks.flock import (
    Course,
    FlockConfig,
    FlockTrainResult,
    _setup,
    crowd_teams,
    flock_setup,
    start_flock,
    train_flock,
)
from boidlab.tasks.follow import (
    FollowConfig,
    TrainResult,
    follow_setup,
    train_follow,
)
from boidlab.tasks.maze import MazeConfig, maze_setup, train_maze


def batchable(config: FlockConfig) -> bool:
    """Whether :func:`train_flock_seeds` trains ``config`` as one batch here: the
    learner's and the follower's feature sets have batched forms on this path and the
    rewards' kernels are usable."""
    return _batched(config.features, config.follow_config.features) and reward_kernels.usable()


def _batched(*features: str) -> bool:
    """Whether every one of these feature sets has its batched form here."""
    return all(get_feature_set(name).batch is not None for name in features)


def train_flock_seeds(
    config: FlockConfig, seeds: Sequence[int], course: Course | None = None
) -> list[FlockTrainResult]:
    """``[train_flock(config, s, course=course) for s in seeds]``, the same results, the
    seeds trained as one batch where :func:`batchable` (else seed by seed). Inside a
    reproduction each seed's result is shared as :func:`train_flock` shares it (on no
    course)."""
    seeds = list(seeds)
    if course is None:
        return _by_batch("flock", config, seeds, batchable, _flock_alone, _train_batch)
    if not batchable(config) or len(seeds) < 2:
        return [train_flock(config, s, course=course) for s in seeds]
    return _train_batch(config, seeds, course=course)


def _flock_alone(config: FlockConfig, seed: int) -> FlockTrainResult:
    return train_flock(config, seed)


def batchable_follow(config: FollowConfig) -> bool:
    """Whether :func:`train_follow_seeds` trains ``config`` as one batch here: the
    learner's feature set has its batched form on this path."""
    return _batched(config.features)


def train_follow_seeds(config: FollowConfig, seeds: Sequence[int]) -> list[TrainResult]:
    """``[train_follow(config, s) for s in seeds]``, the same results, the seeds trained
    as one batch where :func:`batchable_follow` (else seed by seed); shared inside a
    reproduction as :func:`train_follow` shares them."""
    return _by_batch("follow", config, list(seeds), batchable_follow, train_follow, _follow_batch)


def _by_batch(
    kind: str,
    config: Any,
    seeds: list[int],
    can_batch: Callable[[Any], bool],
    alone: Callable[[Any, int], Any],
    together: Callable[[Any, list[int]], list[Any]],
) -> list[Any]:
    """Each seed's result: kept in the reproduction's cache, or trained (one batch for
    the missing seeds where ``can_batch``, else ``alone``), then kept."""
    if not can_batch(config) or len(seeds) < 2:
        return [alone(config, s) for s in seeds]
    done = {s: recall(kind, config, s) for s in seeds}
    missing = [s for s in seeds if done[s] is None]
    if len(missing) == 1:
        done[missing[0]] = alone(config, missing[0])
    elif missing:
        for s, result in zip(missing, together(config, missing), strict=True):
            keep(kind, config, s, result)
            done[s] = result
    return [done[s] for s in seeds]


def _follow_batch(config: FollowConfig, seeds: list[int]) -> list[TrainResult]:
    """q_learn's loop for every seed's follower, in lockstep."""
    learners = [_learner(config) for _ in seeds]
    rewards, td = np.empty((len(seeds), config.episodes)), np.empty((len(seeds), config.episodes))
    for e in range(config.episodes):
        setups = [
            follow_setup(config, learners[w], episode_stream(s, Purpose.TRAIN, e))
            for w, s in enumerate(seeds)
        ]
        rewards[:, e], td[:, e] = _episode(setups, config.steps, e, seeds)
    for learner in learners:
        learner.learning, learner.epsilon = False, 0.0
    return [TrainResult(learners[w], rewards[w], td[w]) for w in range(len(seeds))]


def batchable_maze(config: MazeConfig) -> bool:
    """Whether :func:`train_maze_seeds` trains ``config`` as one batch here: the learner's
    feature set has its batched form on this path."""
    return _batched(config.features)


def train_maze_seeds(config: MazeConfig, seeds: Sequence[int]) -> list[TrainResult]:
    """``[train_maze(config, s) for s in seeds]`` on the train maze, the same results,
    the seeds trained as one batch where :func:`batchable_maze` (else seed by seed):
    every world's follower senses and avoids the walls, every world's leader flies the
    same plan."""
    return _by_batch("maze", config, list(seeds), batchable_maze, _maze_alone, _maze_batch)


def _maze_alone(config: MazeConfig, seed: int) -> TrainResult:
    return train_maze(config, seed)


def _maze_batch(config: MazeConfig, seeds: list[int]) -> list[TrainResult]:
    """q_learn's loop of :func:`train_maze` for every seed, in lockstep."""
    maze = resolve_maze("train")
    learners = [_learner(config) for _ in seeds]
    rewards, td = np.empty((len(seeds), config.episodes)), np.empty((len(seeds), config.episodes))
    for e in range(config.episodes):
        setups = [
            maze_setup(config, maze, learners[w], episode_stream(s, Purpose.TRAIN, e))
            for w, s in enumerate(seeds)
        ]
        rewards[:, e], td[:, e] = _episode(setups, config.steps, e, seeds)
    for learner in learners:
        learner.learning, learner.epsilon = False, 0.0
    return [
        TrainResult(learners[w], rewards[w], td[w], experiment="maze") for w in range(len(seeds))
    ]


def train_noisy_seeds(
    config: FlockConfig, noise: NoiseConfig, seeds: Sequence[int]
) -> list[FlockTrainResult]:
    """The curriculum under sensor noise for each seed, as one batch where
    :func:`batchable`: the same results as ``train_flock(config, s, learner=learner)``
    with a fresh linear learner behind a :class:`NoisyPolicy` of ``noise`` seeded ``s``
    (the noise experiment's learners)."""
    return train_noisy_runs(config, [(noise, s) for s in seeds])


def train_noisy_runs(
    config: FlockConfig, runs: Sequence[tuple[NoiseConfig, int]]
) -> list[FlockTrainResult]:
    """:func:`train_noisy_seeds` for (noise model, seed) pairs of any models, all of them
    one batch where :func:`batchable` (a bigger batch costs less a world): each run's
    result is its own alone."""
    runs = list(runs)
    if not batchable(config) or len(runs) < 2:
        return [train_flock(config, s, learner=_noisy_learner(config, n, s)) for n, s in runs]
    seeds = [s for _, s in runs]
    return _train_batch(config, seeds, lambda w: _noisy_learner(config, *runs[w]))


def _noisy_learner(config: FlockConfig, noise: NoiseConfig, seed: int) -> NoisyPolicy:
    return NoisyPolicy(_learner(config), noise, seed)


def _learner(config: FlockConfig | FollowConfig | MazeConfig) -> LinearQPolicy:
    """A fresh linear learner on ``config``'s features, as q_learn makes one."""
    return LinearQPolicy.fresh(config.features, config.q)


def _train_batch(
    config: FlockConfig,
    seeds: list[int],
    make_learner: Callable[[int], Any] | None = None,
    course: Course | None = None,
) -> list[FlockTrainResult]:
    """The curriculum of :func:`boidlab.tasks.flock.train_flock` for every seed
    (a seed may come more than once), trio and crowd stage in lockstep;
    ``make_learner(w)``: world w's learning policy (default: a fresh linear learner);
    ``course``: among its walls."""
    b = len(seeds)
    once = list(dict.fromkeys(seeds))  # each follower trained once
    trained = dict(zip(once, train_follow_seeds(config.follow_config, once), strict=True))
    followers = [trained[s] for s in seeds]
    follower_files = [
        f.weights_file(config.follow_config, s) for f, s in zip(followers, seeds, strict=True)
    ]
    learners = [make_learner(w) if make_learner else _learner(config) for w in range(b)]
    flyers = [LinearQPolicy(f.feature_set, f.weights) for f in follower_files]
    total = config.training_episodes
    rewards, td = np.empty((b, total)), np.empty((b, total))
    for e in range(config.episodes):  # the trio (q_learn's loop)
        setups = [
            flock_setup(
                config,
                learners[w],
                3,
                episode_stream(s, Purpose.TRAIN, e),
                follower=flyers[w],
                course=course,
            )
            for w, s in enumerate(seeds)
        ]
        rewards[:, e], td[:, e] = _episode(setups, config.steps, e, seeds)
    for learner in learners:
        learner.learning, learner.epsilon = False, 0.0
    if config.crowd_episodes:
        for learner in learners:  # crowd_stage's loop
            learner.learning, learner.epsilon = True, config.crowd_epsilon
        roles = [Role.LEARNER] * (config.crowd_size - 1)
        averages = [
            TailAverage(config.crowd_episodes, config.average_last, learner_of(learner))
            for learner in learners
        ]
        for e in range(config.crowd_episodes):
            index = config.episodes + e
            setups = []
            for w, s in enumerate(seeds):
                streams = episode_stream(s, Purpose.TRAIN, index)
                state, path = start_flock(config, streams, roles, course)
                teams = crowd_teams(config, learners[w])
                setups.append(_setup(config, state, path, teams, streams, course))
            rewards[:, index], td[:, index] = _episode(setups, config.steps, index, seeds)
            for average in averages:
                average.add(e)
        for learner in learners:
            learner.learning, learner.epsilon = False, 0.0
        last = [average.apply() for average in averages]
    else:
        last = [None] * b
    return [
        FlockTrainResult(
            learners[w], follower_files[w], rewards[w], td[w], followers[w].episode_rewards, last[w]
        )
        for w in range(b)
    ]


def _episode(
    setups: list[Setup], steps: int, episode: int, seeds: Sequence[int]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every world's training episode ``episode``, in lockstep (see the module's text);
    returns per world the last team's summed reward (per bird of it) and its mean |TD
    error|, as q_learn and crowd_stage record them, each world checked as q_learn checks
    it (``seeds``: the worlds')."""
    learners = [learner_of(su.teams[-1].policy) for su in setups]
    for p in learners:
        p.reset_td_stats()
    flown = fly_batch(setups, steps)
    rewards = flown.rewards.sum(axis=1) / np.array([su.teams[-1].birds.size for su in setups])
    for p, reward, seed in zip(learners, rewards, seeds, strict=True):
        check_converging(p, reward, episode, f" of seed {seed}")
    return rewards, np.array([p.mean_abs_td for p in learners])
