"""Flocking (Sections 4.2.4 and 5.2.2): the curriculum, and flocks of any size.

The curriculum: a leader flies a smooth random path; a follower trained to
follow it (the follow experiment) flies behind; a third bird learns to flock
with the two. The learned policy is then copied onto every bird of a larger
flock, each acting on its own.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core import backend
from boidlab.core.batch import FlockBatch
from boidlab.core.config import (
    check_fields,
    doc,
    require_choice,
    require_positive,
    require_probability,
    to_dict,
)
from boidlab.core.errors import BoidlabError, ConfigError
from boidlab.core.geometry import distances, heading_vectors, signed_turn, vector_headings
from boidlab.core.leaders import LeaderConfig, LeaderPath, make_leader_path
from boidlab.core.maze import Maze
from boidlab.core.neighbours import count_within
from boidlab.core.overrides import assigned
from boidlab.core.world import FlockState, Role, WorldConfig, make_state, policy_role
from boidlab.features import feature_set_names, get_feature_set
from boidlab.features.flock import centroids_of_others, leader_heading_change
from boidlab.features.maze import WALL_RADIUS, WALL_REACH
from boidlab.io.memo import remembered
from boidlab.io.weights import WeightsFile
from boidlab.metrics.flock import FLOCK_METRICS, batch_flock_metrics, flock_step_metrics
from boidlab.planning.leader import WaypointPath
from boidlab.policies import (
    FollowerRulesPolicy,
    LinearQPolicy,
    Policy,
    QConfig,
)
from boidlab.policies.flock_rules import FlockRulesConfig, FlockRulesPolicy
from boidlab.policies.noisy import PERCEIVED_NAMES, NoisyPolicy, learner_of, parse_noise
from boidlab.policies.qlearning import TailAverage
from boidlab.rewards import kernels as reward_kernels
from boidlab.rewards.flock import FlockReward
from boidlab.sim.episode import Episode, Setup, TaskBase, Team
from boidlab.sim.learning import check_converging, q_learn
from boidlab.sim.loop import run_episode
from boidlab.sim.seeding import Purpose, Streams, episode_stream, episode_streams
from boidlab.tasks.follow import FollowConfig, train_follow
from boidlab.tasks.spec import Option, TaskSpec

LEADER = 0
CROWD_LEARNERS = ("one", "all")


@dataclass(frozen=True)
class FlockConfig:
    """Everything that defines a flocking run."""

    features: str = doc(
        "Feature set of the flocking learner: flock-v1 (the paper's), flock-v2, or boidlab's "
        "flock-v3 to flock-v9 (`boidlab train flock --features flock-v9` trains its whole "
        "recipe, flock_v9_config); flock-walls-v1, -v3, -v4 or -v7 and flock-sight-v4 and "
        "-v7 to -v12 among obstacles.",
        "flock-v1",
    )
    episodes: int = doc("Training episodes of the flocking learner in the trio.", 40)
    steps: int = doc("Steps per training episode.", 400)
    crowd_episodes: int = doc(
        "Episodes of the crowd stage after the trio (beyond the paper): the learner goes on "
        "learning in a flock of crowd_size among greedy copies of itself, refreshed every "
        "episode; 0 stops at the paper's trio.",
        80,
    )
    crowd_size: int = doc("Birds in the crowd stage's flock, the leader included.", 6)
    crowd_learners: str = doc(
        "Who learns in the crowd stage: 'one' bird among greedy copies of itself, refreshed "
        "every episode; or 'all' the birds but the leader, into the one set of shared "
        "weights (one stream of experience from every bird, crowd_size - 1 transitions a "
        "step).",
        "one",
    )
    crowd_epsilon: float = doc("Exploration rate of the learner in the crowd stage.", 0.1)
    average_last: float = doc(
        "Share of the crowd stage's last episodes over which the learned weights are "
        "averaged (Polyak-Ruppert: the mean of the weights each of those episodes ends "
        "with, in place of the last; flock-v6 averages the last half); 0: the last "
        "weights, as the paper's learner. Linear learners only.",
        0.0,
    )
    spacing: float = doc(
        "Typical gap between birds at the start, world units; the flock starts in a "
        "disc behind the leader that gives each bird about this much room.",
        40.0,
    )
    group_radius: float = doc("Birds closer than this are in one group (metrics).", 60.0)
    world: WorldConfig = doc("The world.", WorldConfig())
    leader: LeaderConfig = doc("The leader's flight.", LeaderConfig())
    q: QConfig = doc("The linear Q-learner.", QConfig())
    reward: FlockReward = doc("The flocking reward.", FlockReward())
    rules: FlockRulesConfig = doc("The Reynolds flock.", FlockRulesConfig())
    follow: FollowConfig = doc(
        "How the curriculum's follower is trained (its world and leader are this run's).",
        FollowConfig(),
    )

    def __post_init__(self) -> None:
        check_fields(self, "flock")
        require_choice("flock", "features", self.features, feature_set_names("flock"))
        require_positive("flock", episodes=self.episodes, steps=self.steps)
        require_positive("flock", spacing=self.spacing, group_radius=self.group_radius)
        require_probability(
            "flock", crowd_epsilon=self.crowd_epsilon, average_last=self.average_last
        )
        require_choice("flock", "crowd_learners", self.crowd_learners, CROWD_LEARNERS)
        if self.crowd_episodes < 0:
            raise ConfigError(f"flock.crowd_episodes must be 0 or more, got {self.crowd_episodes}")
        if self.crowd_size < 3:
            raise ConfigError(f"flock.crowd_size must be at least 3, got {self.crowd_size}")
        if self.average_last and not self.crowd_episodes:
            raise ConfigError(
                "flock.average_last averages the crowd stage's weights, but "
                "flock.crowd_episodes is 0"
            )

    @classmethod
    def small(cls, **fields: Any) -> FlockConfig:
        """A curriculum of a few short episodes (the trio, a crowd stage, the follower's
        own training), for tests and quick looks; ``fields`` override it."""
        short = {
            "episodes": 2,
            "steps": 50,
            "crowd_episodes": 1,
            "follow": FollowConfig.small(),
        }
        return cls(**{**short, **fields})

    @property
    def training_episodes(self) -> int:
        """Episodes the flocking learner trains: the trio's, then the crowd stage's."""
        return self.episodes + self.crowd_episodes

    @property
    def follow_config(self) -> FollowConfig:
        """The follower's training configuration, in this run's world and leader."""
        return replace(self.follow, world=self.world, leader=self.leader)


def check_size(size: int) -> None:
    """A flock has a leader and at least one other bird."""
    if not isinstance(size, int) or size < 2:
        raise BoidlabError(f"flock size must be a whole number of at least 2, got {size!r}")


class FlockTask(TaskBase):
    """Reward and metrics of flocking; with a maze (an obstacle course) also its walls.

    Among walls the reward adds ``reward.wall`` for a bird that touches one or
    ends its step within the wall radius, and ``wall_touches`` (birds that ran
    into a wall this step) joins the metrics.
    """

    def __init__(self, config: FlockConfig, maze: Maze | None = None) -> None:
        self.config = config
        self.maze = maze
        self.metric_names = tuple(FLOCK_METRICS) + (("wall_touches",) if maze else ())

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        radius = self.config.world.penalty_radius
        crashes = count_within(after.positions[birds], after.positions, birds, radius)
        if backend.fast_path() and reward_kernels.usable():
            c_before, l_before = reward_kernels.centroid_and_leader_distances(
                before.positions, birds, LEADER
            )
            c_after, l_after = reward_kernels.centroid_and_leader_distances(
                after.positions, birds, LEADER
            )
        else:
            c_before, l_before = _centroid_and_leader_distances(before.positions, birds)
            c_after, l_after = _centroid_and_leader_distances(after.positions, birds)
        turned = None
        if self.config.reward.alignment:
            turned = leader_heading_change(
                before.headings[birds], after.headings[birds][:, None], before.headings[LEADER]
            )[:, 0]
        reward = self.config.reward(crashes, c_before, c_after, l_before, l_after, turned)
        if self.maze is not None:
            close = self.maze.wall_distance(after.positions[birds], WALL_REACH) < WALL_RADIUS
            if after.touched is not None:
                close |= after.touched[birds]
            reward = reward + np.where(close, self.config.reward.wall, 0.0)
        return reward

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        values = flock_step_metrics(
            after.positions,
            after.headings,
            after.roles == Role.LEADER,
            self.config.world.crash_radius,
            self.config.group_radius,
        )
        if self.maze is not None:
            touched = 0 if after.touched is None else int(after.touched.sum())
            values["wall_touches"] = float(touched)
        return values

    def reward_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        birds: NDArray[np.intp],
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`reward` (B, M) in every world: its terms for all worlds in one compiled
        call (:func:`boidlab.rewards.kernels.batch_flock_terms`)."""
        if not (backend.fast_path() and reward_kernels.usable()):
            return super().reward_batch(before, after, birds, touched, roles)
        crashes, cb, ca, lb, la = reward_kernels.batch_flock_terms(
            before.positions, after.positions, birds, LEADER, self.config.world.penalty_radius
        )
        turned = None
        if self.config.reward.alignment:
            turned = leader_heading_change(
                before.headings[:, birds],
                after.headings[:, birds][..., None],
                before.headings[:, LEADER],
            )[..., 0]
        reward = self.config.reward(crashes, cb, ca, lb, la, turned)
        if self.maze is not None:  # among walls, as reward()
            close = self.maze.wall_distance(after.positions[:, birds], WALL_REACH) < WALL_RADIUS
            if touched is not None:
                close |= touched[:, birds]
            reward = reward + np.where(close, self.config.reward.wall, 0.0)
        return reward

    def metrics_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`step_metrics` in every world (B, metrics): every world's flock metrics in
        one compiled call (:func:`boidlab.metrics.flock.batch_flock_metrics`)."""
        values = batch_flock_metrics(
            after.positions,
            after.headings,
            LEADER,
            self.config.world.crash_radius,
            self.config.group_radius,
        )
        if self.maze is None:
            return values
        hits = np.zeros(before.shape[0]) if touched is None else touched.sum(axis=1)
        return np.concatenate([values, hits[:, None]], axis=1)


def _centroid_and_leader_distances(
    positions: NDArray[np.float64], birds: NDArray[np.intp]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The reference of :func:`boidlab.rewards.kernels.centroid_and_leader_distances`."""
    return (
        distances(positions[birds], centroids_of_others(positions, birds)),
        distances(positions[birds], positions[LEADER]),
    )


def start_flock(
    config: FlockConfig, streams: Streams, roles: list[Role], course: Course | None = None
) -> tuple[FlockState, LeaderPath]:
    """The leader at its path's start, the others in a disc behind it.

    roles: one per bird after the leader. Headings within 30 degrees of the
    leader's, speeds the leader's. On a course the leader flies its plan
    (:func:`course_leader`), or straight over the walls to the goal.
    """
    if course is None:
        path = make_leader_path(config.leader, config.world)
    elif course.leader_over_walls:
        path = StraightPath(config.leader, config.world, course.maze)
    else:
        path = course_leader(config, course.maze)
    leader_pos, leader_heading = path.start(streams.leader)
    rng = streams.init
    n_others = len(roles)
    radius = max(config.spacing, config.spacing * np.sqrt(n_others) / 1.8)
    behind = leader_pos - heading_vectors(leader_heading) * (radius + config.world.crash_radius)
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n_others))
    theta = rng.uniform(0.0, 360.0, n_others)
    others = behind + r[:, None] * heading_vectors(theta)
    headings = leader_heading + rng.uniform(-30.0, 30.0, n_others)
    state = make_state(
        np.vstack([leader_pos, others]),
        np.concatenate([[leader_heading], headings]),
        np.full(n_others + 1, config.leader.speed),
        [Role.LEADER, *roles],
    )
    return state, path


@dataclass(frozen=True)
class Course:
    """Walls for a flock to fly among, and how its leader crosses them.

    ``leader_over_walls``: the leader flies straight from the maze's start to
    its goal over every wall (a leader higher up, or a virtual one); else it
    plans its way round them (:func:`course_leader`).
    """

    maze: Maze
    leader_over_walls: bool = False


class StraightPath(LeaderPath):
    """Straight from a maze's start to its goal at the leader's speed; lands at the goal."""

    def __init__(self, config: LeaderConfig, world: WorldConfig, maze: Maze) -> None:
        super().__init__(config, world)
        self.origin, self.goal = maze.centre(maze.start), maze.centre(maze.goal)

    def start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        return self.origin.copy(), float(vector_headings(self.goal - self.origin))

    def control(
        self, position: np.ndarray, heading: float, speed: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        if np.linalg.norm(self.goal - position) <= max(speed, 1e-9):
            return 0.0, -speed  # landed
        turn = signed_turn(heading, float(vector_headings(self.goal - position)))
        return float(np.clip(turn, -12.0, 12.0)), self._hold_speed(speed)

    def flies_as(self, other: LeaderPath) -> bool:
        """The same start, goal and speed (the flight draws nothing)."""
        return (
            isinstance(other, StraightPath)
            and other.config == self.config
            and np.array_equal(other.origin, self.origin)
            and np.array_equal(other.goal, self.goal)
        )


def course_leader(config: FlockConfig, maze: Maze) -> LeaderPath:
    """A leader that plans its way through ``maze`` (uniform cost search, smoothed),
    keeping three cells from walls where it can; each maze is planned once."""
    key = (id(maze), config.leader, config.world)
    if key not in _PLANS or _PLANS[key][0] is not maze:
        _PLANS[key] = (maze, WaypointPath(config.leader, config.world, maze, clearance=3))
    return copy.copy(_PLANS[key][1])


_PLANS: dict[tuple[int, LeaderConfig, WorldConfig], tuple[Maze, WaypointPath]] = {}


def flock_roles(policy: str, size: int, follower: bool = False) -> NDArray[np.int8]:
    """(size,) the roles of a flock of ``size`` flown by the policy called ``policy``: the
    leader, the follower (bird 1) if there is one, then the policy's birds."""
    n_follow = 1 if follower else 0
    role = policy_role(policy, Role.LEARNER)
    return np.array(
        [Role.LEADER] + [Role.FOLLOWER] * n_follow + [role] * (size - 1 - n_follow), np.int8
    )


def flock_setup(
    config: FlockConfig,
    policy: Policy,
    size: int,
    streams: Streams,
    follower: Policy | None = None,
    course: Course | None = None,
) -> Setup:
    """``size`` birds: the leader, the follower if given (bird 1), the rest ``policy``'s.

    On a course (walls and obstacles) every move but an overflying leader's is
    checked against the walls.
    """
    check_size(size)
    n_follow = 1 if follower is not None else 0
    if size - 1 - n_follow < 1:
        raise BoidlabError(f"a flock of {size} with a follower leaves no bird for the policy")
    roles = list(flock_roles(policy.name, size, follower is not None)[1:])
    state, path = start_flock(config, streams, roles, course)
    teams = [Team(np.arange(1 + n_follow, size), policy)]
    if follower is not None:
        teams.insert(0, Team(np.array([1]), follower))
    return _setup(config, state, path, teams, streams, course)


def _setup(
    config: FlockConfig,
    state: FlockState,
    path: LeaderPath,
    teams: list[Team],
    streams: Streams,
    course: Course | None,
) -> Setup:
    if course is None:
        return Setup(state, path, LEADER, teams, FlockTask(config), config.world, streams)
    exempt = (LEADER,) if course.leader_over_walls else ()
    task = FlockTask(config, course.maze)
    return Setup(state, path, LEADER, teams, task, config.world, streams, course.maze, exempt)


def run_flock_episode(
    config: FlockConfig,
    policy: Policy,
    size: int,
    streams: Streams,
    steps: int,
    *,
    follower: Policy | None = None,
    record: bool = False,
    metrics: bool = True,
    course: Course | None = None,
) -> Episode:
    """One flock episode (see :func:`flock_setup`)."""
    setup = flock_setup(config, policy, size, streams, follower, course)
    return run_episode(setup, steps, record=record, metrics=metrics)


@dataclass
class FlockTrainResult:
    """A trained flocking bird, the follower it trained beside, and its learning curve.

    episode_rewards and episode_td_errors run over the trio's episodes, then the
    crowd stage's (``config.episodes`` and ``config.crowd_episodes`` of them).
    last_weights: where the crowd stage averaged the weights (``config.average_last``),
    those its last episode ended with, which the same curriculum without the average
    learns (:meth:`unaveraged`); else None.
    """

    policy: Any
    follower: WeightsFile
    episode_rewards: NDArray[np.float64]
    episode_td_errors: NDArray[np.float64]
    follower_rewards: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    last_weights: NDArray[np.float64] | None = None

    def unaveraged(self) -> FlockTrainResult:
        """The result of the same training without the average (:func:`unaveraged`'s
        configuration: flock-v6's is flock-v5's), which flies the same episodes and
        updates to the bit and keeps the last weights: one training gives both."""
        if self.last_weights is None:
            raise ValueError("this training did not average its weights")
        learner = learner_of(self.policy)
        features = UNAVERAGED_FEATURES.get(learner.feature_set.name, learner.feature_set.name)
        policy = LinearQPolicy(
            get_feature_set(features),
            self.last_weights,
            config=learner.config,
            n_updates=learner.n_updates_,
        )
        return replace(self, policy=policy, last_weights=None)

    def weights_file(self, config: FlockConfig, seed: int) -> WeightsFile:
        """The flocking policy as a weights file; the follower's weights travel inside."""
        follower = {
            "features": self.follower.feature_set.name,
            "weights": dict(
                zip(
                    self.follower.feature_set.feature_names,
                    map(float, self.follower.weights),
                    strict=True,
                )
            ),
            "n_updates": self.follower.n_updates,
        }
        return WeightsFile(
            feature_set=self.policy.feature_set,
            weights=self.policy.weights_.copy(),
            n_updates=self.policy.n_updates_,
            seed=seed,
            config={"experiment": "flock", **to_dict(config), "follower": follower},
        )


def follower_from_weights(weights: WeightsFile) -> LinearQPolicy | None:
    """The curriculum's follower stored inside a flock weights file, if there is one."""
    data = weights.config.get("follower")
    if not isinstance(data, dict):
        return None
    try:
        fs = get_feature_set(str(data["features"]))
        w = [float(data["weights"][name]) for name in fs.feature_names]
    except (KeyError, TypeError, ValueError, BoidlabError):
        raise BoidlabError("the follower stored in the weights file is malformed") from None
    if not np.isfinite(w).all():
        raise BoidlabError(
            "the follower stored in the weights file has a weight that is not finite"
        )
    return LinearQPolicy(fs, w)


def train_flock(
    config: FlockConfig,
    seed: int,
    *,
    follower: WeightsFile | None = None,
    progress: Callable[[int, float], None] | None = None,
    learner: Any = None,
    course: Course | None = None,
) -> FlockTrainResult:
    """The curriculum: train (or take) the follower, Q-learn the third bird in the
    trio, then let it go on learning in a crowd of copies of itself (:func:`crowd_stage`).

    ``learner``: a fresh learning policy to train instead of the linear
    Q-learner (a :class:`boidlab.policies.deep.DQNPolicy`); the follower is
    the linear one of the follow experiment either way. ``course``: train
    among its walls and obstacles (the trio and the crowd). The plain
    curriculum's result (no learner, follower, course or progress given) is
    shared inside a reproduction (:mod:`boidlab.io.memo`).
    """
    if learner is None and follower is None and progress is None and course is None:
        return remembered(
            "flock", config, seed, lambda: _train_flock(config, seed, None, None, None, None)
        )
    return _train_flock(config, seed, follower, progress, learner, course)


def _train_flock(
    config: FlockConfig,
    seed: int,
    follower: WeightsFile | None,
    progress: Callable[[int, float], None] | None,
    learner: Any,
    course: Course | None,
) -> FlockTrainResult:
    follower_rewards = np.zeros(0)
    if follower is None:
        trained = train_follow(config.follow_config, seed)
        follower = trained.weights_file(config.follow_config, seed)
        follower_rewards = trained.episode_rewards
    follower_policy = LinearQPolicy(follower.feature_set, follower.weights)
    # The follower's rewards are not the learner's: q_learn counts the last team alone.
    policy, rewards, td = q_learn(
        config.features,
        config.q,
        config.episodes,
        seed,
        lambda p, streams: run_flock_episode(
            config,
            p,
            3,
            streams,
            config.steps,
            follower=follower_policy,
            metrics=False,
            course=course,
        ),
        learner=learner,
        progress=progress,
    )
    last = None
    if config.crowd_episodes:
        policy, crowd_rewards, crowd_td, last = crowd_stage(
            config, policy, seed, progress=progress, course=course
        )
        rewards = np.concatenate([rewards, crowd_rewards])
        td = np.concatenate([td, crowd_td])
    return FlockTrainResult(policy, follower, rewards, td, follower_rewards, last)


def crowd_teams(config: FlockConfig, policy: Any) -> list[Team]:
    """The crowd stage's teams for one episode, the learning one last: the learner
    (bird 1) and greedy copies of it as it is now (``config.crowd_learners`` 'one'), or
    every bird but the leader learning into ``policy`` ('all')."""
    if config.crowd_learners == "all":
        return [Team(np.arange(1, config.crowd_size), policy)]
    return [
        Team(np.arange(2, config.crowd_size), policy.frozen_copy()),
        Team(np.array([1]), policy),
    ]


def crowd_stage(
    config: FlockConfig,
    policy: Any,
    seed: int,
    *,
    progress: Callable[[int, float], None] | None = None,
    course: Course | None = None,
) -> tuple[Any, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
    """Go on training ``policy`` where it will fly: among copies of itself.

    Beyond the paper. In each of ``config.crowd_episodes`` episodes one bird
    learns in a flock of ``config.crowd_size`` (the leader, the learner and
    greedy copies of the learner as it was at the episode's start,
    ``policy.frozen_copy()``), or every bird learns into the shared weights
    (``config.crowd_learners`` 'all'; :func:`crowd_teams`). In the trio a third
    bird seldom meets two others at once, so the Crash-bird weights it learns vary from seed to
    seed; in the crowd it meets them often. Episode e continues the training
    stream at index ``config.episodes + e``; the learner keeps what it has
    learned (and, for the linear one, its step size keeps counting down).
    Returns the policy, greedy again, per episode the reward of a learning bird (the
    learners' sum over the episode, divided by their number) and the mean |TD error|,
    and where it averaged the weights (``config.average_last``) those the last episode
    ended with (else None).
    """
    policy.learning, policy.epsilon = True, config.crowd_epsilon
    average = TailAverage(config.crowd_episodes, config.average_last, learner_of(policy))
    rewards = np.empty(config.crowd_episodes)
    td = np.empty(config.crowd_episodes)
    for e in range(config.crowd_episodes):
        index = config.episodes + e
        streams = episode_stream(seed, Purpose.TRAIN, index)
        roles = [Role.LEARNER] * (config.crowd_size - 1)
        state, path = start_flock(config, streams, roles, course)
        teams = crowd_teams(config, policy)
        setup = _setup(config, state, path, teams, streams, course)
        policy.reset_td_stats()
        episode = run_episode(setup, config.steps, metrics=False)
        rewards[e] = episode.team_rewards[:, -1].sum() / teams[-1].birds.size
        td[e] = policy.mean_abs_td
        check_converging(policy, rewards[e], index)
        average.add(e)
        if progress is not None:
            progress(index, float(rewards[e]))
    policy.learning, policy.epsilon = False, 0.0
    return policy, rewards, td, average.apply()


def make_flock_policy(
    name: str, config: FlockConfig, *, weights: WeightsFile | None = None, epsilon: float = 0.0
) -> Policy:
    """The flock policy called ``name`` (q needs weights): :meth:`TaskSpec.make_policy`."""
    return SPEC.make_policy(name, config, weights=weights, epsilon=epsilon)


def evaluate_flock(
    config: FlockConfig,
    policy: Policy,
    size: int,
    seed: int,
    steps: int,
    *,
    follower: Policy | None = None,
    record: bool = False,
    course: Course | None = None,
) -> Episode:
    """One evaluation run of a flock of ``size``; the seed fixes the leader and the start."""
    (streams,) = episode_streams(seed, Purpose.EVAL, 1)
    return run_flock_episode(
        config, policy, size, streams, steps, follower=follower, record=record, course=course
    )


def evaluate_seeds(
    config: FlockConfig,
    policies: Sequence[Policy],
    size: int,
    seeds: Sequence[int],
    steps: int,
    record_at: Sequence[int] = (),
) -> tuple[dict[str, NDArray[np.float64]], dict[int, tuple[NDArray[np.float64], ...]]]:
    """The flock of ``size`` evaluated over ``seeds`` as one batch of worlds, the flock
    of ``seeds[k]`` flown by ``policies[k]`` (every bird but the leader; policies that
    do not learn).

    Each world starts as :func:`evaluate_flock` starts it for its seed (the same flock,
    leader and path), and all fly as one batch (:func:`boidlab.sim.loop.fly_batch`), so
    each seed flies as :func:`evaluate_flock` flies it; the Reynolds flock (one
    :class:`FlockRulesPolicy` for all) decides and moves in one compiled call.

    Returns metric name -> (seeds, steps), and for each step t in ``record_at`` the
    worlds after it: positions (seeds, N, 2) and headings (seeds, N) (an episode's
    ``positions[t]`` and ``headings[t]``). The Reynolds batch sums each bird's
    neighbours over all pairs where a world alone goes over its cells, so chaos makes
    its runs part from :func:`evaluate_flock`'s after some steps: the same flocks,
    not the same last digits.
    """
    from boidlab.sim.loop import fly_batch

    if len(policies) != len(seeds):
        raise BoidlabError(f"{len(seeds)} seeds need as many policies, got {len(policies)}")
    if any(getattr(p, "learning", False) for p in policies):
        raise BoidlabError("evaluate_seeds flies policies that do not learn (learning=False)")
    setups = [
        flock_setup(config, policy, size, episode_streams(seed, Purpose.EVAL, 1)[0])
        for policy, seed in zip(policies, seeds, strict=True)
    ]
    flown = fly_batch(setups, steps, metrics=True, record=bool(record_at), scored=False)
    recorded: dict[int, tuple[NDArray[np.float64], ...]] = {}
    if record_at:
        assert flown.positions is not None and flown.headings is not None
        for t in sorted(set(record_at)):
            recorded[t] = (flown.positions[t].copy(), flown.headings[t].copy())
    return flown.metrics, recorded


def evaluate_rules_seeds(
    config: FlockConfig,
    size: int,
    seeds: Sequence[int],
    steps: int,
    record_at: Sequence[int] = (),
) -> tuple[dict[str, NDArray[np.float64]], dict[int, tuple[NDArray[np.float64], ...]]]:
    """The Reynolds flock of ``size`` over ``seeds`` as one batch (:func:`evaluate_seeds`)."""
    policy = FlockRulesPolicy(config.rules)
    return evaluate_seeds(config, [policy] * len(seeds), size, seeds, steps, record_at)


def default_follower(config: FlockConfig) -> Policy:
    """The follower used at size 3 when no trained one is given: the rule-based one."""
    return FollowerRulesPolicy(config.follow.rules)


def trained_too_close(
    config: FlockConfig, weights: Any, overrides: Sequence[str] = ()
) -> FlockConfig:
    """``config`` with the too-close factor the flock weights were trained with.

    The learner's too-close radius is part of its policy (its Crash-bird features), so a
    run takes it from the weights file unless ``overrides`` (``--set`` assignments) name
    it; files written before the setting existed were trained with 1.
    """
    if not isinstance(weights, WeightsFile):
        return config
    if assigned(overrides, "world.too_close_factor") is not None:
        return config
    world = weights.config.get("world")
    stored = world.get("too_close_factor", 1.0) if isinstance(world, dict) else 1.0
    try:
        factor = float(stored)
        return replace(config, world=replace(config.world, too_close_factor=factor))
    except (TypeError, ValueError, BoidlabError):
        raise BoidlabError(
            f"the weights file's world.too_close_factor is not usable: {stored!r}"
        ) from None


def _follower_file(path: str) -> WeightsFile | None:
    from boidlab.io.weights import load_weights

    return load_weights(path, task="follow") if path else None


def trio_follower(config: FlockConfig, options: Any) -> Policy | None:
    """The follower (bird 1) of a run's trio: given (``follower``, or the weights file
    ``follower_weights``), else the one inside the flock's weights, else the rule-based
    one; None for a flock of any other size."""
    fw = _follower_file(options.get("follower_weights", ""))  # checked at every size
    if options["size"] != 3:
        return None
    follower = options.get("follower")
    if follower is None:
        if fw is not None:
            follower = LinearQPolicy(fw.feature_set, fw.weights)
    weights = options.get("weights")
    if follower is None and isinstance(weights, WeightsFile):
        follower = follower_from_weights(weights)
    return follower or default_follower(config)


def _weights_run(
    result: FlockTrainResult, config: FlockConfig, seed: int, options: Any
) -> WeightsFile:
    """A trained result's weights file, recording the configuration it trained with (and
    the noise model it sensed through, if any)."""
    weights = result.weights_file(for_size(config, options.get("size", 0)), seed)
    noise = parse_noise(options.get("noise", "none"))
    if noise is None:
        return weights
    return replace(weights, config={**weights.config, "noise": to_dict(noise)})


def _sensing(policy: Policy, seed: int, options: Any) -> Policy:
    """The flock's policy behind the run's noise model (``noise``), seeded as the noise
    report seeds each run's: by the run's seed."""
    noise = parse_noise(options.get("noise", "none"))
    return policy if noise is None else NoisyPolicy(policy, noise, seed)


def _check_size_option(size: Any) -> None:
    """A flock size, or 0 (training: the configuration's own)."""
    if size != 0:
        check_size(size)


def _setup_run(config: FlockConfig, policy: Policy, streams: Streams, options: Any) -> Setup:
    return flock_setup(config, policy, options["size"], streams, trio_follower(config, options))


FLOCK_V3_REWARD = FlockReward(alignment=5.0, closer=3.0)
"""flock-v3's reward: the paper's terms (the crash replacing the others), +3 rather than
+5 for a step closer to the leader, and 5 per radian turned towards its heading."""
FLOCK_V3_CROWD = 32
"""flock-v3's crowd-stage flock, the leader included."""


def flock_v3_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v3 trains with (docs/flock-v3.md): its features (flock-v2's
    and the change of the angle to the leader's heading), :data:`FLOCK_V3_REWARD`, and a
    crowd stage in a flock of :data:`FLOCK_V3_CROWD`; ``fields`` override it."""
    base: dict[str, Any] = {
        "features": "flock-v3",
        "crowd_size": FLOCK_V3_CROWD,
        "reward": FLOCK_V3_REWARD,
    }
    return FlockConfig(**{**base, **fields})


def flock_v4_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v4 trains with (docs/flock-v3.md): flock-v3's recipe over
    the flock-v4 features (its neighbourhood the 7 nearest birds); ``fields`` override it."""
    return flock_v3_config(**{"features": "flock-v4", **fields})


def flock_v5_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v5 trains with (docs/flock-v3.md): flock-v4's recipe over the
    flock-v5 features (flock-v4's and the leader's closeness); ``fields`` override it."""
    return flock_v3_config(**{"features": "flock-v5", **fields})


FLOCK_V6_AVERAGE = 0.5
"""flock-v6 averages its weights over this share of the crowd stage's last episodes."""
_FLOCK_V6: dict[str, Any] = {"features": "flock-v6", "average_last": FLOCK_V6_AVERAGE}


def flock_v6_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v6 trains with (docs/flock-v3.md): flock-v5's recipe, the
    learned weights the mean of those the last :data:`FLOCK_V6_AVERAGE` of the crowd
    stage's episodes end with; ``fields`` override it."""
    return flock_v3_config(**{**_FLOCK_V6, **fields})


_FLOCK_V7: dict[str, Any] = {**_FLOCK_V6, "features": "flock-v7"}


def flock_v7_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v7 trains with (docs/flock-v3.md): flock-v6's recipe over
    the flock-v7 features (flock-v5's, its crash features measured to the others moved
    by the local flow); ``fields`` override it."""
    return flock_v3_config(**{**_FLOCK_V7, **fields})


FLOCK_V8_TOO_CLOSE = 1.1
"""flock-v8's too-close factor (world.too_close_factor): the smallest of those measured
(1.25, 1.15, 1.1, 1.05, 1.0) at which every one of 10 training seeds crashes no more
than the rules in the flock of 16 (docs/flock-v3.md)."""
_FLOCK_V8: dict[str, Any] = {
    **_FLOCK_V7,
    "features": "flock-v8",
    "world": WorldConfig(too_close_factor=FLOCK_V8_TOO_CLOSE),
}


def flock_v8_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v8 trains with (docs/flock-v3.md): flock-v7's recipe over
    the flock-v8 features (flock-v7's, the closeness features soft at their radius), at a
    too-close radius of :data:`FLOCK_V8_TOO_CLOSE` crash radii; ``fields`` override it."""
    return flock_v3_config(**{**_FLOCK_V8, **fields})


FLOCK_V9_TOO_CLOSE = 1.05
"""flock-v9's too-close factor (world.too_close_factor): tighter than flock-v8's, for the
spacing of a flock of 64 (docs/flock-v3.md, what was tried on flock-v8's recipe)."""
FLOCK_V9_SIZE = 64
"""The flock flock-v9's crowd stage flies (crowd_size, the leader included)."""
_FLOCK_V9: dict[str, Any] = {
    **_FLOCK_V8,
    "features": "flock-v9",
    "world": WorldConfig(too_close_factor=FLOCK_V9_TOO_CLOSE),
    "crowd_size": FLOCK_V9_SIZE,
    "reward": replace(FLOCK_V3_REWARD, alignment=8.0, closer=5.0),
}


def flock_v9_config(**fields: Any) -> FlockConfig:
    """The configuration flock-v9 trains with (docs/flock-v3.md): flock-v8's recipe over
    the flock-v9 features (flock-v8's, the pull to the leader grown with the square root
    of its distance), its crowd stage a flock of :data:`FLOCK_V9_SIZE`, 8 a radian for
    turning to the leader's heading and +5 for a step closer to it, at a too-close
    radius of :data:`FLOCK_V9_TOO_CLOSE` crash radii; ``fields`` override it."""
    return flock_v3_config(**{**_FLOCK_V9, **fields})


UNAVERAGED_FEATURES = {"flock-v6": "flock-v5"}
"""A recipe named for its averaging and the one it averages (the same features)."""


def unaveraged(config: FlockConfig) -> FlockConfig:
    """The configuration that trains as ``config`` does but keeps the weights its last
    crowd episode ends with: no average (flock-v6's recipe: flock-v5's)."""
    features = UNAVERAGED_FEATURES.get(config.features, config.features)
    return replace(config, average_last=0.0, features=features)


def averaged_twins(configs: Mapping[str, FlockConfig]) -> dict[str, str]:
    """Of named configurations, those another one's training gives as well
    (:meth:`FlockTrainResult.unaveraged`): name -> the name of the averaging one."""
    return {
        name: source
        for source, averaged in configs.items()
        if averaged.average_last
        for name, config in configs.items()
        if name != source and config == unaveraged(averaged)
    }


LENGTHS = ("episodes", "steps", "crowd_episodes", "follow")
"""The fields that say how long a curriculum trains (a reproduction's scale)."""


def flock_v3_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v3's recipe trained as long as ``base`` is (its :data:`LENGTHS`), as a
    reproduction trains it beside the paper's learner; ``fields`` override it."""
    return flock_v3_config(**{k: getattr(base, k) for k in LENGTHS}, **fields)


def flock_v4_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v4's recipe trained as long as ``base`` is, as :func:`flock_v3_like`."""
    return flock_v3_like(base, **{"features": "flock-v4", **fields})


def flock_v5_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v5's recipe trained as long as ``base`` is, as :func:`flock_v3_like`."""
    return flock_v3_like(base, **{"features": "flock-v5", **fields})


def flock_v6_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v6's recipe trained as long as ``base`` is, as :func:`flock_v3_like`."""
    return flock_v3_like(base, **{**_FLOCK_V6, **fields})


def flock_v7_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v7's recipe trained as long as ``base`` is, as :func:`flock_v3_like`."""
    return flock_v3_like(base, **{**_FLOCK_V7, **fields})


def flock_v8_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v8's recipe trained as long as ``base`` is, as :func:`flock_v3_like`."""
    return flock_v3_like(base, **{**_FLOCK_V8, **fields})


def flock_v9_like(base: FlockConfig, **fields: Any) -> FlockConfig:
    """flock-v9's recipe trained as long as ``base`` is, as :func:`flock_v3_like` (its
    crowd stage still the flock of :data:`FLOCK_V9_SIZE`)."""
    return flock_v3_like(base, **{**_FLOCK_V9, **fields})


def for_size(config: FlockConfig, size: int) -> FlockConfig:
    """``config`` trained for a flock of ``size`` (its crowd stage flies that many, the
    leader included); 0 leaves it as it is."""
    if size == 0:
        return config
    if not isinstance(size, int) or size < 3:
        raise ConfigError(
            f"--size of training must be 3 or more birds (the leader included), got {size!r}"
        )
    return replace(config, crowd_size=size)


def _train_run(
    config: FlockConfig, seed: int, options: Any, progress: Any, learner: Any
) -> FlockTrainResult:
    config = for_size(config, options.get("size", 0))
    follower = _follower_file(options.get("follower_weights", ""))
    noise = parse_noise(options.get("noise", "none"))
    if noise is not None:  # the learner senses through it, the trio's follower does not
        base = learner if learner is not None else LinearQPolicy.fresh(config.features, config.q)
        learner = NoisyPolicy(base, noise, seed)
    if progress is None and learner is None and follower is None:
        return train_flock(config, seed)  # shared inside a reproduction
    return train_flock(config, seed, follower=follower, progress=progress, learner=learner)


def _summarize(config: FlockConfig, episode: Episode, options: Any) -> dict[str, float]:
    return {m: float(episode.metrics[m].mean()) for m in FLOCK_METRICS}


def _flock_rules(config: FlockConfig) -> Policy:
    return FlockRulesPolicy(config.rules)


def _title(options: Any) -> str:
    noise = options.get("noise", "none")
    sensing = "" if parse_noise(noise) is None else f", sensing through {noise}"
    return f"flock of {options['size']}{sensing}"


SPEC = TaskSpec(
    name="flock",
    summary="learn to flock (the paper's curriculum), fly a flock of any size",
    config=FlockConfig,
    rules={"rules": _flock_rules},
    setup=_setup_run,
    train=_train_run,
    summarize=_summarize,
    metrics=FLOCK_METRICS,
    formats=dict.fromkeys(FLOCK_METRICS, ".3f"),
    default_metric="separation",
    eval_steps=5000,
    title=_title,
    options=(
        Option(
            "size",
            int,
            "birds in the flock, leader included (16)",
            16,
            train_default=0,
            check=_check_size_option,
            train_help="train for a flock of this many birds, leader included: the crowd "
            "stage flies that many (default 0: the configuration's crowd_size, 6; "
            "flock-v3's 32)",
        ),
        Option(
            "follower_weights",
            str,
            "weights.json of a trained follower (training: default train one first, same "
            "seed; a trio's run: default the one inside --weights, else rules)",
            "",
            train_default="",
            check=_follower_file,
            sweep=False,
        ),
        Option(
            "noise",
            str,
            "the flock (learned or rules) senses through this noise model, "
            "KIND:STRENGTH[:track] (gaussian, dropout, delay or fov, e.g. gaussian:0.25; "
            ":track: each bird tracks what it senses over time; default none)",
            "none",
            train_default="none",
            check=parse_noise,
            train_help="the learner learns sensing through this noise model, "
            "KIND:STRENGTH[:track] (gaussian, dropout, delay or fov, e.g. gaussian:0.25; "
            f":track: tracking what it senses over time; default none): {PERCEIVED_NAMES}",
        ),
    ),
    adapt=trained_too_close,
    sensing=_sensing,
    recipes={
        "flock-v3": flock_v3_config,
        "flock-v4": flock_v4_config,
        "flock-v5": flock_v5_config,
        "flock-v6": flock_v6_config,
        "flock-v7": flock_v7_config,
        "flock-v8": flock_v8_config,
        "flock-v9": flock_v9_config,
    },
    weights=_weights_run,
)
"""The flock experiment, as the CLI, the sweeps, the viewer and the API see it."""
