"""The authors' protocol as one frozen set of choices, every one a named setting.

What each field means, and where in the authors' scripts it comes from, is in
docs/paper.md. The bugs of their code are switches whose default is what the
code does (the protocol reproduces their tables); turning one off shows its
effect. ``boidlab reproduce --set authors.FIELD=VALUE`` changes any of them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from boidlab.core.config import check_fields, doc, require_positive, require_probability
from boidlab.core.errors import ConfigError
from boidlab.metrics.flock import AUTHORS_FLOCK_METRICS, FlockMetricsDefinition
from boidlab.metrics.follow import AUTHORS_FOLLOW_METRICS, FollowMetricsConfig

SWITCHES = (
    "second_is_nearest",
    "update_with_next_features",
    "follow_alignment_plus_90",
    "flock_alignment_plus_90",
    "float_wall_lookup",
    "mirrored_learner_velocity",
)
"""The fields that are bugs of the authors' code (true: as the code does it)."""


@dataclass(frozen=True)
class AuthorsProtocol:
    """Everything the authors' code chose: world, birds, features, rewards, learning,
    schedules and measurement (docs/paper.md)."""

    # The bugs, as switches.
    second_is_nearest: bool = doc(
        "Bug: the flock feature Crash-bird2 is 1 / distance of the nearest too-close bird "
        "again (an index bug), not of the second nearest.",
        True,
    )
    update_with_next_features: bool = doc(
        "Bug: the flock trainer scores and updates the action it took with the features of "
        "taking it again from the next state, phi(s', a) and Q(s', a), not phi(s, a).",
        True,
    )
    follow_alignment_plus_90: bool = doc(
        "Bug: the shipped follow metric adds 90 degrees to a learned follower's heading "
        "(alignment about 61). The paper's 24.1 is reproduced without it, so it is off.",
        False,
    )
    flock_alignment_plus_90: bool = doc(
        "Bug: the flock metric adds 90 degrees to every learned bird's heading (the tables "
        "were made so); false measures learned birds by their true heading.",
        True,
    )
    float_wall_lookup: bool = doc(
        "Bug: the maze feature very_nearby looks up float positions in a map of whole "
        "pixels, so off whole pixels it reads 'wall' everywhere (a constant); false looks "
        "at the pixels round the bird.",
        True,
    )
    mirrored_learner_velocity: bool = doc(
        "Bug: a rule-based bird reads a learning bird's velocity with its x mirrored "
        "(the learning bird moves along (sin h, -cos h) but reports (-sin h, -cos h)).",
        True,
    )

    # The world and the birds.
    width: float = doc("Width of the area, world units (the screen, 1000).", 1000.0)
    height: float = doc("Height of the area, world units (600).", 600.0)
    crash_radius: float = doc("The too-close radius of features and rewards (30).", 30.0)
    max_speed: float = doc(
        "A learning bird's speed bound, and a rule bird's bound on each velocity component.",
        3.0,
    )
    start_speed: float = doc("A learning bird's speed at the start (2).", 2.0)
    leader_speed: float = doc("The evaluation and flock leader's speed (2).", 2.0)
    jump_every: int = doc(
        "The leader's heading jumps every this many steps (its counter runs 0..20: 21).", 21
    )
    jump_low: float = doc("The jump multiplies the leader's angle by at least this...", 0.8)
    jump_high: float = doc("...and at most this (so jumps reach about 72 degrees).", 1.2)
    edge_margin: float = doc("Within this of an edge the leader turns 90 degrees a step.", 10.0)
    circle_speed: float = doc("The follow trainer's circling leader: its speed (3)...", 3.0)
    circle_turn: float = doc("...and its turn, degrees a step (1).", 1.0)
    rules_cohesion: float = doc("A rule bird's cohesion divisor (mean offset / 100).", 100.0)
    rules_alignment: float = doc("A rule bird's velocity-matching divisor (mean / 8).", 8.0)
    rules_separation: float = doc("A rule bird's separation divisor (/ 5).", 5.0)
    maze_rules_cap: float = doc("The maze rule bird's velocity component bound (4).", 4.0)
    flock_move: float = doc(
        "The flock features' candidate move, world units: always this long, whatever the "
        "speed change (so speed changes never change them and ties go to +0.3).",
        3.0,
    )

    # Learning.
    follow_gamma: float = doc("Discount of the follow learner (0.05).", 0.05)
    flock_gamma: float = doc("Discount of the flock learner (0.75).", 0.75)
    maze_gamma: float = doc("Discount of the maze learner (0.05).", 0.05)
    follow_eta0: float = doc("Step size scale of the follow learner: eta0 / sqrt(t).", 0.1)
    flock_eta0: float = doc("Step size scale of the flock learner.", 0.1)
    maze_eta0: float = doc("Step size scale of the maze learner (1 / sqrt(t)).", 1.0)
    train_epsilon: float = doc("Exploration while training, follow and flock (0.2).", 0.2)
    maze_train_epsilon: float = doc("Exploration while training in the maze (0.1).", 0.1)
    eval_epsilon: float = doc(
        "Exploration while evaluating follow and flock: their logs say 'explore = .2'.", 0.2
    )
    maze_eval_epsilon: float = doc("Exploration while evaluating in the maze (0).", 0.0)

    # Schedules.
    follow_episodes: int = doc("Follow training: episodes (22)...", 22)
    follow_steps: int = doc("...of this many steps, on the circling leader (1000).", 1000)
    flock_episodes: int = doc("Flock training: episodes (20)...", 20)
    flock_steps: int = doc("...of this many steps (1000).", 1000)
    maze_episodes: int = doc("Maze training: trials on the train maze (100)...", 100)
    maze_steps: int = doc("...of this many steps; also the length of a maze run (1200).", 1200)
    eval_steps: int = doc("Steps of a follow or flock evaluation run (5000).", 5000)
    maze_runs: int = doc("Maze evaluation runs per maze (20).", 20)

    # Measurement.
    separation_radius: float = doc("The flock metric counts pairs closer than this (20).", 20.0)
    metric_stride: int = doc("The flock metrics are taken every this many steps (10).", 10)

    def __post_init__(self) -> None:
        check_fields(self, "authors")  # switches true or false, numbers finite
        counts = (
            "jump_every",
            "follow_episodes",
            "follow_steps",
            "flock_episodes",
            "flock_steps",
            "maze_episodes",
            "maze_steps",
            "eval_steps",
            "maze_runs",
            "metric_stride",
        )
        for name in counts:
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(
                    f"authors.{name} must be a whole number of at least 1, got {value!r}"
                )
        require_positive(
            "authors",
            width=self.width,
            height=self.height,
            crash_radius=self.crash_radius,
            max_speed=self.max_speed,
            leader_speed=self.leader_speed,
            circle_speed=self.circle_speed,
            rules_cohesion=self.rules_cohesion,
            rules_alignment=self.rules_alignment,
            rules_separation=self.rules_separation,
            maze_rules_cap=self.maze_rules_cap,
            flock_move=self.flock_move,
            follow_eta0=self.follow_eta0,
            flock_eta0=self.flock_eta0,
            maze_eta0=self.maze_eta0,
            separation_radius=self.separation_radius,
        )
        require_probability(
            "authors",
            follow_gamma=self.follow_gamma,
            flock_gamma=self.flock_gamma,
            maze_gamma=self.maze_gamma,
            train_epsilon=self.train_epsilon,
            maze_train_epsilon=self.maze_train_epsilon,
            eval_epsilon=self.eval_epsilon,
            maze_eval_epsilon=self.maze_eval_epsilon,
        )
        if not 0 <= self.start_speed <= self.max_speed:
            raise ConfigError(
                f"authors.start_speed must be between 0 and max_speed ({self.max_speed}), "
                f"got {self.start_speed!r}"
            )
        if not 0 < self.jump_low <= self.jump_high:
            raise ConfigError(
                f"authors.jump_low ({self.jump_low}) must be above 0 and at most "
                f"authors.jump_high ({self.jump_high})"
            )

    @classmethod
    def small(cls, **changes: object) -> AuthorsProtocol:
        """The protocol with short schedules (a few episodes and steps): for tests and
        quick looks, never for numbers set beside the paper's."""
        short = {
            "follow_episodes": 2,
            "follow_steps": 60,
            "flock_episodes": 2,
            "flock_steps": 60,
            "maze_episodes": 2,
            "maze_steps": 80,
            "eval_steps": 120,
            "maze_runs": 2,
        }
        return cls(**{**short, **changes})  # type: ignore[arg-type]

    @property
    def follow_metrics(self) -> FollowMetricsConfig:
        """The follow table's definitions under this protocol."""
        offset = 90.0 if self.follow_alignment_plus_90 else 0.0
        return replace(AUTHORS_FOLLOW_METRICS, learner_heading_offset=offset)

    @property
    def flock_metrics(self) -> FlockMetricsDefinition:
        """The flock tables' definitions under this protocol."""
        return replace(
            AUTHORS_FLOCK_METRICS,
            crash_radius=self.separation_radius,
            stride=self.metric_stride,
            learner_heading_offset=90.0 if self.flock_alignment_plus_90 else 0.0,
        )
