"""Follow a planning leader through a maze (Section 5.2.3)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.batch import FlockBatch
from boidlab.core.config import check_fields, doc, require_choice, require_positive
from boidlab.core.errors import BoidlabError, ConfigError
from boidlab.core.geometry import distances, heading_vectors
from boidlab.core.leaders import LeaderConfig
from boidlab.core.maze import Maze
from boidlab.core.world import FlockState, Role, WorldConfig, make_state, policy_role
from boidlab.features import feature_set_names
from boidlab.features.maze import WALL_RADIUS, WALL_REACH
from boidlab.io.weights import WeightsFile
from boidlab.mazes import resolve_maze
from boidlab.metrics.follow import FollowMetricsConfig
from boidlab.metrics.maze import MAZE_METRICS, lost_leader_events
from boidlab.planning.leader import WaypointPath
from boidlab.policies import (
    FollowerRulesConfig,
    FollowerRulesPolicy,
    Policy,
    QConfig,
)
from boidlab.policies.wall_rules import WallAwareFollowerPolicy, WallRulesConfig
from boidlab.rewards.maze import MazeReward
from boidlab.sim.episode import Episode, Setup, TaskBase, Team
from boidlab.sim.learning import q_learn
from boidlab.sim.loop import run_episode
from boidlab.sim.seeding import Purpose, Streams, episode_streams
from boidlab.tasks.follow import TrainResult
from boidlab.tasks.spec import Option, TaskSpec

LEADER = 0
FOLLOWER = 1
MAZE_POLICIES = ("q", "rules", "rules-walls", "random")


@dataclass(frozen=True)
class MazeConfig:
    """Everything that defines a maze run (the maze itself is chosen per run)."""

    features: str = doc(
        "Feature set of the learner: maze-v1 with an intercept. The maze reward's size "
        "grows with the distance to the leader (dist / 8, -dist / 2); without an intercept "
        "the linear Q can only carry that through the inverse-distance feature, which "
        "then outweighs the too-close one.",
        "maze-v1+bias",
    )
    episodes: int = doc("Training trials on the train maze (the paper: 100).", 30)
    steps: int = doc("Steps per trial and per evaluation run (the paper: 1200).", 1200)
    start_distance: float = doc("How far behind the leader the follower starts.", 40.0)
    turn_limit: float = doc("Largest turn of the maze leader, degrees per step.", 12.0)
    clearance: int = doc("Cells the leader's plan keeps from walls where the maze allows.", 1)
    lost_distance: float = doc("Farther than this from the leader counts as lost...", 150.0)
    lost_steps: int = doc("...when it lasts this many steps in a row.", 50)
    world: WorldConfig = doc("The world (its width and height are the maze's).", WorldConfig())
    leader: LeaderConfig = doc("The leader (its speed; the path is the plan).", LeaderConfig())
    q: QConfig = doc("The linear Q-learner.", QConfig())
    reward: MazeReward = doc("The maze reward.", MazeReward())
    metrics: FollowMetricsConfig = doc("The ideal distance band.", FollowMetricsConfig())
    rules: FollowerRulesConfig = doc("The rule-based follower.", FollowerRulesConfig())
    wall_rules: WallRulesConfig = doc("How rules-walls keeps off walls.", WallRulesConfig())

    @classmethod
    def small(cls, **fields: Any) -> MazeConfig:
        """A few short training trials, for tests and quick looks; ``fields`` override."""
        return cls(**{"episodes": 2, "steps": 150, **fields})

    def __post_init__(self) -> None:
        check_fields(self, "maze")
        require_choice("maze", "features", self.features, feature_set_names("maze"))
        require_positive("maze", episodes=self.episodes, steps=self.steps)
        require_positive(
            "maze",
            start_distance=self.start_distance,
            turn_limit=self.turn_limit,
            lost_distance=self.lost_distance,
            lost_steps=self.lost_steps,
        )
        if self.clearance < 0:
            raise ConfigError(f"maze.clearance must be 0 or more, got {self.clearance}")


class MazeTask(TaskBase):
    """The follower's reward and per-step metrics in a maze."""

    metric_names = ("wall_touches", "ideal_distance", "leader_distance")

    def __init__(self, config: MazeConfig) -> None:
        self.config = config

    def reward(
        self, before: FlockState, after: FlockState, birds: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        touched = np.zeros(birds.shape, bool) if after.touched is None else after.touched[birds]
        return self.config.reward(
            touched,
            distances(before.positions[birds], before.positions[LEADER]),
            distances(after.positions[birds], after.positions[LEADER]),
            self.config.world.crash_radius,
        )

    def step_metrics(self, before: FlockState, after: FlockState) -> dict[str, float]:
        followers = np.flatnonzero(after.roles != Role.LEADER)
        d = distances(after.positions[followers], after.positions[LEADER])
        touched = 0 if after.touched is None else int(after.touched[followers].sum())
        band = self.config.metrics
        return {
            "wall_touches": float(touched),
            "ideal_distance": float(np.sum(band.in_band(d))),
            "leader_distance": float(d.mean()),
        }

    def reward_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        birds: NDArray[np.intp],
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`reward` (B, M) in every world, with its operations."""
        d_before = distances(before.positions[:, birds], before.positions[:, LEADER, None])
        d_after = distances(after.positions[:, birds], after.positions[:, LEADER, None])
        hit = np.zeros(d_after.shape, bool) if touched is None else touched[:, birds]
        return self.config.reward(hit, d_before, d_after, self.config.world.crash_radius)

    def metrics_batch(
        self,
        before: FlockBatch,
        after: FlockBatch,
        touched: NDArray[np.bool_] | None,
        roles: NDArray[np.int8],
    ) -> NDArray[np.float64]:
        """:meth:`step_metrics` in every world (B, metrics), with its operations."""
        followers = np.flatnonzero(roles != Role.LEADER)
        d = distances(after.positions[:, followers], after.positions[:, LEADER, None])
        hits = 0 if touched is None else touched[:, followers].sum(axis=1)
        out = np.empty((before.shape[0], 3))
        out[:, 0] = hits
        out[:, 1] = np.sum(self.config.metrics.in_band(d), axis=1)
        out[:, 2] = d.mean(axis=1)
        return out


def leader_path(config: MazeConfig, maze: Maze) -> WaypointPath:
    """The leader's plan through ``maze`` (uniform cost search, smoothed)."""
    return WaypointPath(
        config.leader,
        config.world,
        maze,
        turn_limit=config.turn_limit,
        clearance=config.clearance,
    )


def start_state(
    config: MazeConfig, maze: Maze, path: WaypointPath, streams: Streams, role: Role
) -> FlockState:
    """The leader at the start; the follower behind it, on free ground clear of the walls
    (the first clear one of 19 directions, in an order the seed draws), heading within 5
    degrees of the leader's (a continuous draw: no two seeds start the same episode)."""
    leader_pos, leader_heading = path.start(streams.leader)
    angles = leader_heading + 180.0 + streams.init.permutation(np.arange(-90, 91, 10))
    spots = leader_pos + config.start_distance * heading_vectors(angles)
    clear = maze.wall_distance(spots, WALL_REACH) > WALL_RADIUS
    if not clear.any():
        spots, clear = leader_pos[None, :] + np.zeros((1, 2)), np.array([True])
    spot = spots[np.argmax(clear)]
    heading = leader_heading + streams.init.uniform(-5.0, 5.0)
    return make_state(
        [leader_pos, spot],
        [leader_heading, heading],
        [config.leader.speed, 0.0],
        [Role.LEADER, role],
    )


def maze_setup(config: MazeConfig, maze: Maze, policy: Policy, streams: Streams) -> Setup:
    """The start of a maze run: the planning leader and one follower flown by ``policy``."""
    path = leader_path(config, maze)
    state = start_state(config, maze, path, streams, policy_role(policy.name, Role.FOLLOWER))
    team = Team(np.array([FOLLOWER]), policy)
    return Setup(state, path, LEADER, [team], MazeTask(config), config.world, streams, maze)


def run_maze_episode(
    config: MazeConfig,
    maze: Maze,
    policy: Policy,
    streams: Streams,
    steps: int,
    *,
    record: bool = False,
    metrics: bool = True,
) -> Episode:
    """One run of ``policy`` following the planning leader through ``maze``."""
    setup = maze_setup(config, maze, policy, streams)
    return run_episode(setup, steps, record=record, metrics=metrics)


def train_maze(
    config: MazeConfig,
    seed: int,
    maze: Maze | None = None,
    progress: Callable[[int, float], None] | None = None,
    *,
    learner: Any = None,
) -> TrainResult:
    """Q-learn the maze follower over ``config.episodes`` trials (default: the train maze).

    ``learner``: a fresh learning policy to train instead of the linear one.
    """
    maze = maze or resolve_maze("train")
    policy, rewards, td = q_learn(
        config.features,
        config.q,
        config.episodes,
        seed,
        lambda p, streams: run_maze_episode(config, maze, p, streams, config.steps, metrics=False),
        learner=learner,
        progress=progress,
    )
    return TrainResult(policy, rewards, td, experiment="maze")


def make_maze_policy(
    name: str, config: MazeConfig, *, weights: WeightsFile | None = None, epsilon: float = 0.0
) -> Policy:
    """The maze follower called ``name``: q (needs weights), rules, rules-walls or random
    (:meth:`TaskSpec.make_policy`)."""
    return SPEC.make_policy(name, config, weights=weights, epsilon=epsilon)


def evaluate_maze(
    config: MazeConfig,
    maze: Maze,
    policy: Policy,
    seed: int,
    run: int = 0,
    *,
    steps: int | None = None,
    record: bool = False,
) -> Episode:
    """Evaluation run number ``run`` of seed ``seed`` (its own start and exploration)."""
    streams = episode_streams(seed, Purpose.EVAL, run + 1)[run]
    return run_maze_episode(config, maze, policy, streams, steps or config.steps, record=record)


def evaluate_maze_runs(
    config: MazeConfig,
    maze: Maze,
    policies: Sequence[Policy],
    runs: Sequence[tuple[int, int]],
    *,
    steps: int | None = None,
    record: bool = False,
) -> list[Episode]:
    """``[evaluate_maze(config, maze, p, seed, run) for p, (seed, run) in ...]``, the
    same episodes, flown as one batch of worlds (one a run): the leader's plan once for
    all, linear followers through the batch kernels, rule-based ones in one array call,
    any other policy world by world (see
    :func:`boidlab.training.batch.fly_batch`). ``record``: every run's
    positions, headings and speeds too."""
    from boidlab.sim.loop import fly_evaluation

    if len(policies) != len(runs):
        raise BoidlabError(f"{len(runs)} runs need as many policies, got {len(policies)}")
    setups = [
        maze_setup(config, maze, p, episode_streams(seed, Purpose.EVAL, run + 1)[run])
        for p, (seed, run) in zip(policies, runs, strict=True)
    ]
    return fly_evaluation(setups, policies, steps or config.steps, record=record)


def summarize_maze_run(config: MazeConfig, episode: Episode) -> dict[str, float]:
    """The maze metrics of one run."""
    return {
        "total_reward": episode.total_reward,
        "wall_touches": float(episode.metrics["wall_touches"].sum()),
        "ideal_distance": float(episode.metrics["ideal_distance"].sum()),
        "lost_leader": float(
            lost_leader_events(
                episode.metrics["leader_distance"], config.lost_distance, config.lost_steps
            )
        ),
    }


def maze_of(value: str | Maze) -> Maze:
    """A run's ``maze`` option as a maze: one already made, a shipped one's name or a
    maze file's path."""
    return value if isinstance(value, Maze) else resolve_maze(value)


def _check_maze(value: str | Maze) -> None:
    maze_of(value)


def _setup_run(config: MazeConfig, policy: Policy, streams: Streams, options: Any) -> Setup:
    return maze_setup(config, maze_of(options["maze"]), policy, streams)


def _train_run(
    config: MazeConfig, seed: int, options: Any, progress: Any, learner: Any
) -> TrainResult:
    return train_maze(config, seed, maze_of(options["maze"]), progress, learner=learner)


def _summarize(config: MazeConfig, episode: Episode, options: Any) -> dict[str, float]:
    return summarize_maze_run(config, episode)


def _weights_run(result: TrainResult, config: MazeConfig, seed: int, options: Any) -> WeightsFile:
    wf = result.weights_file(config, seed)
    wf.config["maze"] = maze_of(options["maze"]).name
    return wf


def _track(config: MazeConfig, options: Any) -> dict[str, Any]:
    maze = maze_of(options["maze"])
    return {
        "walls": maze.walls,
        "cell_size": maze.cell_size,
        "waypoints": leader_path(config, maze).waypoints,
    }


def _title(options: Any) -> str:
    return f"maze {maze_of(options['maze']).name}"


def _rules(config: MazeConfig) -> Policy:
    return FollowerRulesPolicy(config.rules)


def _rules_walls(config: MazeConfig) -> Policy:
    return WallAwareFollowerPolicy(config.rules, config.wall_rules)


SPEC = TaskSpec(
    name="maze",
    summary="learn to follow a planning leader through a maze",
    config=MazeConfig,
    rules={"rules": _rules, "rules-walls": _rules_walls},
    setup=_setup_run,
    train=_train_run,
    summarize=_summarize,
    metrics=MAZE_METRICS,
    formats=dict.fromkeys(MAZE_METRICS, ".1f"),
    default_metric="total_reward",
    eval_steps=1200,
    sweep_steps=1200,
    title=_title,
    options=(
        Option(
            "maze",
            str,
            "maze file, or train / test (default: train to learn, test to evaluate)",
            "test",
            train_default="train",
            check=_check_maze,
        ),
    ),
    train_unit="trial",
    weights=_weights_run,
    track=_track,
)
"""The maze experiment, as the CLI, the sweeps, the viewer and the API see it."""
