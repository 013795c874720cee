"""Splitting around an obstacle and merging again (the paper's Section 6.2, third question).

An obstacle course: an open field walled round, with round obstacles in the
leader's way. The leader plans its path through it with uniform cost search
(as in the maze); the flock follows. An obstacle wider than the flock cannot
be passed on one side without crowding, so the flock either splits around it
and merges again behind it, or squeezes past on the leader's side. Birds
sense obstacles as they sense walls: the learner through ``flock-walls-v1``
(flock-v1 plus maze-v1's wall feature), the Reynolds flock through the
``rules-walls`` urge. The learner is trained with the flocking curriculum
(trio, then crowd stage) in the course itself. boidlab's own learners among
obstacles (:func:`with_learner`) are flock-v4's recipe with the wall feature
(``flock-walls-v4``), and the same seeing its leader by line of sight
(``flock-sight-v4``, :mod:`boidlab.features.sight`), which trains behind a leader
that goes round the obstacles, flock-v7's recipe seeing the same way
(``flock-sight-v7``), and that looking all the way round, its crash penalty narrower
(``flock-sight-v8``), and that parting to each bird's own side of an obstacle
(``flock-sight-v9``) and keeping to it, never closing on a wall it is near
(``flock-sight-v10``), and that with flock-v8's soft closeness and recipe
(``flock-sight-v11``), and that pulled as flock-v9 is, for flock-v9's recipe
(``flock-sight-v12``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.config import check_fields, doc, require_choice, require_positive
from boidlab.core.errors import ConfigError
from boidlab.core.maze import Maze
from boidlab.core.world import Role
from boidlab.io.weights import WeightsFile
from boidlab.metrics import catalog
from boidlab.policies import Policy
from boidlab.policies.flock_rules import FlockRulesPolicy
from boidlab.policies.wall_rules import WallAwareFollowerPolicy, WallRulesConfig
from boidlab.sim.episode import Episode, Setup
from boidlab.sim.seeding import Streams
from boidlab.tasks.flock import (
    Course,
    FlockConfig,
    FlockTrainResult,
    check_size,
    evaluate_flock,
    flock_setup,
    flock_v4_like,
    flock_v7_like,
    flock_v8_like,
    flock_v9_like,
    train_flock,
)
from boidlab.tasks.spec import Option, TaskSpec

Obstacle = tuple[float, float, float]
TRAINING_LEADERS = ("as-run", "over", "round")
"""How the leader may cross the course in training (``SplitConfig.training_leader``)."""


@dataclass(frozen=True)
class CourseConfig:
    """An open field, walled round, with round obstacles; the leader flies start to goal."""

    width: float = doc("Width of the field, world units.", 2400.0)
    height: float = doc("Height of the field, world units.", 800.0)
    cell_size: float = doc("Cell size of the wall grid, world units.", 20.0)
    start: tuple[float, float] = doc("Where the leader starts (x, y).", (450.0, 400.0))
    goal: tuple[float, float] = doc("Where the leader lands (x, y).", (2250.0, 400.0))
    obstacles: tuple[Obstacle, ...] = doc(
        "Round obstacles (x, y, radius), world units.", ((1000.0, 400.0, 80.0),)
    )

    def __post_init__(self) -> None:
        for name in ("start", "goal", "obstacles"):
            value = getattr(self, name)
            if isinstance(value, list):  # as read back from JSON or a --set
                fixed = tuple(tuple(v) for v in value) if name == "obstacles" else tuple(value)
                object.__setattr__(self, name, fixed)
        check_fields(self, "course")
        require_positive("course", width=self.width, height=self.height, cell_size=self.cell_size)
        for name in ("start", "goal"):
            p = getattr(self, name)
            if len(p) != 2 or not (0 < p[0] < self.width and 0 < p[1] < self.height):
                raise ConfigError(f"course.{name} must be a point inside the field, got {p!r}")
        if not self.obstacles:
            raise ConfigError("course.obstacles must name at least one (x, y, radius)")
        for ob in self.obstacles:
            if len(ob) != 3 or not all(isinstance(v, int | float) for v in ob) or ob[2] <= 0:
                raise ConfigError(f"course.obstacles: each must be (x, y, radius > 0), got {ob!r}")


def obstacle_course(course: CourseConfig) -> Maze:
    """The course as a wall grid: the border and every cell whose centre lies in an obstacle."""
    s = course.cell_size
    cols, rows = math.ceil(course.width / s), math.ceil(course.height / s)
    x = (np.arange(cols) + 0.5) * s
    y = (np.arange(rows) + 0.5) * s
    walls = np.zeros((rows, cols), dtype=bool)
    walls[[0, -1], :] = True
    walls[:, [0, -1]] = True
    for ox, oy, r in course.obstacles:
        walls |= (x[None, :] - ox) ** 2 + (y[:, None] - oy) ** 2 <= r**2
    start = (int(course.start[1] // s), int(course.start[0] // s))
    goal = (int(course.goal[1] // s), int(course.goal[0] // s))
    for name, cell in (("start", start), ("goal", goal)):
        if walls[cell]:
            raise ConfigError(f"course.{name} lies inside an obstacle or the border")
    return Maze(walls, start, goal, s, name="course", source="<obstacle course>")


@dataclass(frozen=True)
class SplitConfig:
    """Everything that defines an obstacle-course run."""

    flock: FlockConfig = doc(
        "The flocking learner and its curriculum (features flock-walls-v1).",
        FlockConfig(features="flock-walls-v1"),
    )
    course: CourseConfig = doc("The obstacle course.", CourseConfig())
    walls: WallRulesConfig = doc("How the Reynolds flock keeps off obstacles.", WallRulesConfig())
    leader_over_obstacles: bool = doc(
        "The leader flies straight from start to goal over the obstacles (a leader higher "
        "up, or a virtual one), so the flock meets each obstacle head on; false: it plans "
        "its way round them as in the maze, and the flock mostly squeezes past on its side.",
        True,
    )
    training_leader: str = doc(
        "How the leader crosses the course while the flock trains: 'as-run' (as "
        "leader_over_obstacles says), 'over' the obstacles or 'round' them (planned, so "
        "that flying after the leader is never a way into an obstacle).",
        "as-run",
    )
    steps: int = doc("Steps of an evaluation run.", 850)
    settle: int = doc("Steps one group must last to count as merged.", 10)

    @classmethod
    def small(cls, **fields: Any) -> SplitConfig:
        """A short curriculum among the obstacles and a short run, for tests and quick
        looks; ``fields`` override."""
        flock = FlockConfig.small(features="flock-walls-v1")
        return cls(**{"flock": flock, "steps": 200, **fields})

    def __post_init__(self) -> None:
        check_fields(self, "split")
        require_choice("split", "training_leader", self.training_leader, TRAINING_LEADERS)
        if self.steps < 1:
            raise ConfigError(f"split.steps must be a whole number of at least 1, got {self.steps}")
        if self.settle < 1:
            raise ConfigError(f"split.settle must be a whole number >= 1, got {self.settle}")


BOIDLAB_LEARNERS = (
    "flock-walls-v4",
    "flock-sight-v4",
    "flock-sight-v7",
    "flock-sight-v8",
    "flock-sight-v9",
    "flock-sight-v10",
    "flock-sight-v11",
    "flock-sight-v12",
)
"""boidlab's own learners among obstacles (docs/flock-v3.md)."""

SIGHT_V8_PENALTY = 1.1
"""The crash penalty radius of the learners in :data:`NARROW_PENALTY`, in crash radii
(``world.penalty_factor``; their crash-bird features keep flock-v7's too-close radius of
1.25)."""

NARROW_PENALTY = ("flock-sight-v8", "flock-sight-v9", "flock-sight-v10")
"""The learners among obstacles whose crash penalty is narrower than their crash features
(:data:`SIGHT_V8_PENALTY`)."""


def with_learner(config: SplitConfig, features: str) -> SplitConfig:
    """``config`` with boidlab's learner ``features`` (one of :data:`BOIDLAB_LEARNERS`):
    flock-v4's recipe at ``config``'s lengths (flock-v7's, its weights averaged, for
    flock-sight-v7, and that with the crash penalty at :data:`SIGHT_V8_PENALTY` crash
    radii for flock-sight-v8 to flock-sight-v10; flock-v8's, one radius of 1.1 crash radii
    for both, for flock-sight-v11; flock-v9's, its crowd stage 64 birds, for
    flock-sight-v12); the sight learners train behind a leader that plans
    its way round the obstacles (``training_leader = "round"``)."""
    require_choice("split", "learner", features, BOIDLAB_LEARNERS)
    if features == "flock-sight-v12":
        like = flock_v9_like
    elif features == "flock-sight-v11":
        like = flock_v8_like
    elif features == "flock-sight-v7" or features in NARROW_PENALTY:
        like = flock_v7_like
    else:
        like = flock_v4_like
    flock = like(config.flock, features=features)
    if features in NARROW_PENALTY:
        flock = replace(flock, world=replace(flock.world, penalty_factor=SIGHT_V8_PENALTY))
    if features.startswith("flock-sight-"):
        return replace(config, flock=flock, training_leader="round")
    return replace(config, flock=flock)


def make_split_policy(name: str, config: SplitConfig, weights: Any = None) -> Policy:
    """``q`` (the learned flock, needs weights), ``rules`` (Reynolds with the wall urge)
    or ``random``: :meth:`TaskSpec.make_policy`."""
    return SPEC.make_policy(name, config, weights=weights)


def split_course(config: SplitConfig) -> Course:
    """The course's walls and how the leader crosses them."""
    return Course(obstacle_course(config.course), config.leader_over_obstacles)


def split_training_course(config: SplitConfig) -> Course:
    """The course's walls and how the leader crosses them while the flock trains
    (``config.training_leader``)."""
    over = {"as-run": config.leader_over_obstacles, "over": True, "round": False}
    return Course(obstacle_course(config.course), over[config.training_leader])


def train_split(config: SplitConfig, seed: int, course: Course | None = None) -> FlockTrainResult:
    """The flocking curriculum (trio, then crowd) flown in the obstacle course, the
    leader crossing it as ``config.training_leader`` says."""
    return train_flock(config.flock, seed, course=course or split_training_course(config))


def evaluate_split(
    config: SplitConfig, policy: Policy, size: int, seed: int, *, course: Course | None = None
) -> Episode:
    """One run of a flock of ``size`` through the course, recorded."""
    course = course or split_course(config)
    flock = config.flock
    return evaluate_flock(flock, policy, size, seed, config.steps, record=True, course=course)


def passage(
    positions: NDArray[np.float64], is_leader: NDArray[np.bool_], course: CourseConfig
) -> tuple[int, int]:
    """Steps (enter, clear) of the flock past the first obstacle: the first step any
    bird is within 2 radii before its centre line, and the first step every bird is
    past its far edge (T if never)."""
    ox, _, r = course.obstacles[0]
    x = positions[:, ~is_leader, 0]
    t = positions.shape[0]
    near = np.flatnonzero((x > ox - 2 * r).any(axis=1))
    past = np.flatnonzero((x > ox + r).all(axis=1))
    enter = int(near[0]) if near.size else t
    clear = int(past[0]) if past.size else t
    return enter, max(clear, enter)


def merge_time(groups: NDArray[np.float64], clear: int, settle: int) -> float:
    """Steps after ``clear`` until the flock is one group for ``settle`` steps in a row
    (0 if it already is; nan if it never is)."""
    one = np.asarray(groups) <= 1
    run = 0
    for t in range(clear, one.size):  # a scan over time steps, not birds
        run = run + 1 if one[t] else 0
        if run >= settle:
            return float(t - settle + 1 - clear)
    return float("nan")


def stranded(
    positions: NDArray[np.float64], is_leader: NDArray[np.bool_], course: CourseConfig
) -> int:
    """Birds (the leader aside) not past the first obstacle's far edge at the last step
    of ``positions`` (T, N, 2)."""
    ox, _, r = course.obstacles[0]
    return int((positions[-1, ~is_leader, 0] <= ox + r).sum())


def summarize_split(
    config: SplitConfig, episode: Episode, is_leader: NDArray[np.bool_], maze: Maze
) -> dict[str, float]:
    """A run's numbers: flock metrics (means over steps), obstacle touches, the most
    groups while passing, whether it split, the time to merge behind the obstacle, how
    long the flock took to pass it (nan if some bird never did) and how many birds never
    did."""
    assert episode.positions is not None
    m = episode.metrics
    enter, clear = passage(episode.positions, is_leader, config.course)
    passed = clear < episode.positions.shape[0]
    groups = m["groups"]
    during = groups[enter : clear + 1] if clear > enter else groups[enter : enter + 1]
    inside = maze.is_wall(episode.positions[:, ~is_leader])
    merged = merge_time(groups, min(clear, groups.size - 1), config.settle)
    return {
        "cohesion": float(m["cohesion"].mean()),
        "separation": float(m["separation"].mean()),
        "alignment": float(m["alignment"].mean()),
        "groups": float(groups.mean()),
        "wall_touches": float(m["wall_touches"].sum()),
        "inside_obstacle": float(inside.sum()),
        "max_groups_passing": float(during.max()) if during.size else 1.0,
        "split": float(during.max() > 1) if during.size else 0.0,
        "merge_time": merged,
        "passage_steps": float(clear - enter) if passed else float("nan"),
        "stranded": float(stranded(episode.positions, is_leader, config.course)),
    }


SPLIT_METRICS: dict[str, str] = catalog.descriptions(catalog.SPLIT)
"""The course's metrics (:data:`boidlab.metrics.catalog.SPLIT`)."""
HIGHER_IS_BETTER: dict[str, bool] = catalog.directions(catalog.SPLIT)


def _setup_run(config: SplitConfig, policy: Policy, streams: Streams, options: Any) -> Setup:
    return flock_setup(config.flock, policy, options["size"], streams, course=split_course(config))


def _train_run(
    config: SplitConfig, seed: int, options: Any, progress: Any, learner: Any
) -> FlockTrainResult:
    return train_split(config, seed)


def _summarize(config: SplitConfig, episode: Episode, options: Any) -> dict[str, float]:
    is_leader = episode.final.roles == Role.LEADER
    return summarize_split(config, episode, is_leader, split_course(config).maze)


def _weights_run(
    result: FlockTrainResult, config: SplitConfig, seed: int, options: Any
) -> WeightsFile:
    return result.weights_file(config.flock, seed)


def _rules(config: SplitConfig) -> Policy:
    return WallAwareFollowerPolicy(walls=config.walls, base=FlockRulesPolicy(config.flock.rules))


def _title(options: Any) -> str:
    return f"obstacle course, flock of {options['size']}"


SPEC = TaskSpec(
    name="split",
    summary="a flock round the obstacles of a course: does it split, and merge again?",
    config=SplitConfig,
    rules={"rules": _rules},
    setup=_setup_run,
    train=_train_run,
    summarize=_summarize,
    metrics=SPLIT_METRICS,
    formats=dict.fromkeys(SPLIT_METRICS, ".3g"),
    default_metric="max_groups_passing",
    eval_steps=850,
    sweep_steps=850,
    title=_title,
    options=(
        Option("size", int, "birds in the flock, leader included (16)", 16, check=check_size),
    ),
    deep=False,
    records=True,
    weights=_weights_run,
    weights_task="flock",
    section="flock",
    recipes={name: partial(with_learner, SplitConfig(), name) for name in BOIDLAB_LEARNERS},
)
"""The obstacle course (the paper's future work), as the CLI, the sweeps, the viewer and
the API see it: trained with the flocking curriculum among the obstacles."""
