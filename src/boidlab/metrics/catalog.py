"""Every metric boidlab reports, once: what it measures, its unit and which way is
better. The task modules' metric tables (``FLOCK_METRICS``, ``HIGHER_IS_BETTER``, ...),
the report's tables, ``boidlab eval`` and docs/metrics.md all read it.

``python -m boidlab.metrics.catalog`` prints docs/metrics.md.
"""

from __future__ import annotations

from dataclasses import dataclass

BETTER = ("lower", "higher", "none")
MARKERS = {"lower": "↓", "higher": "↑", "none": ""}
"""The mark beside a metric's name in a table: which way is better."""
LEGEND = "↓: lower is better; ↑: higher is better; no mark: neither (a description)."


@dataclass(frozen=True)
class Metric:
    """One metric: its name, what it measures, its unit and which way is better."""

    name: str
    description: str
    unit: str
    better: str

    def __post_init__(self) -> None:
        if self.better not in BETTER:
            raise ValueError(f"metric {self.name}: better must be one of {BETTER}")

    @property
    def higher_is_better(self) -> bool:
        """For a winner between two policies (a metric with no better way: False)."""
        return self.better == "higher"

    @property
    def label(self) -> str:
        """The name with its direction mark, as a table's row shows it."""
        mark = MARKERS[self.better]
        return f"{self.name} {mark}" if mark else self.name

    @property
    def meaning(self) -> str:
        """The description with its unit and direction, as ``boidlab eval`` prints it."""
        unit = f", {self.unit}" if self.unit else ""
        way = {"lower": "; lower is better", "higher": "; higher is better", "none": ""}
        return f"{self.description}{unit}{way[self.better]}"


def _table(*metrics: Metric) -> dict[str, Metric]:
    return {m.name: m for m in metrics}


FOLLOW = _table(
    Metric(
        "good_follows", "steps on which the follower got closer to the leader", "steps", "higher"
    ),
    Metric("ideal_distance", "steps ending at a distance in the ideal band", "steps", "higher"),
    Metric("crashes", "steps ending closer than the crash distance", "steps", "lower"),
    Metric(
        "alignment",
        "mean heading difference, equation (8) with the fold of equation (3)",
        "degrees",
        "lower",
    ),
    Metric("alignment_circular", "mean smallest angle between the headings", "degrees", "lower"),
)
"""The follow experiment's metrics (Section 5.2.1), in report order."""

FLOCK = _table(
    Metric(
        "cohesion", "mean distance to the flock's centroid, equation (1)", "world units", "lower"
    ),
    Metric("separation", "pairs of birds closer than the crash radius", "pairs per step", "lower"),
    Metric(
        "alignment", "equation (2): mean |fold(mean heading) - fold(heading)|", "degrees", "lower"
    ),
    Metric(
        "alignment_circular",
        "mean smallest angle to the flock's circular mean heading",
        "degrees",
        "lower",
    ),
    Metric("polarization", "|mean unit heading vector|: 1 when all fly the same way", "", "higher"),
    Metric("nearest_neighbour", "mean distance to the nearest other bird", "world units", "none"),
    Metric(
        "leader_distance", "mean distance of the other birds to the leader", "world units", "lower"
    ),
    Metric(
        "groups",
        "connected groups of birds within the group radius of each other (1: one flock)",
        "groups",
        "lower",
    ),
)
"""The flock metrics (Section 5.2.2, then boidlab's), in report order."""

MAZE = _table(
    Metric("total_reward", "the paper's measure: the reward summed over the run", "", "higher"),
    Metric("wall_touches", "moves stopped by a wall", "moves", "lower"),
    Metric("ideal_distance", "steps ending 28 to 40 units from the leader", "steps", "higher"),
    Metric(
        "lost_leader",
        "times the follower was over 150 units away for 50 steps in a row",
        "times",
        "lower",
    ),
)
"""The maze experiment's metrics (Section 5.2.3 and beyond)."""

SPLIT = _table(
    FLOCK["cohesion"],
    FLOCK["separation"],
    Metric("alignment", "mean heading difference, equation (2)", "degrees", "lower"),
    Metric("groups", "groups the flock is in, on average (1: one flock)", "groups", "lower"),
    Metric("wall_touches", "moves stopped by an obstacle or wall", "moves", "lower"),
    Metric(
        "inside_obstacle",
        "bird-steps inside an obstacle (0 unless a bird overflies one)",
        "bird-steps",
        "lower",
    ),
    Metric(
        "max_groups_passing", "the most groups while passing the first obstacle", "groups", "none"
    ),
    Metric("split", "1 if the flock split round the first obstacle, else 0", "", "none"),
    Metric(
        "merge_time",
        "steps after the obstacle until one group again (nan: never)",
        "steps",
        "lower",
    ),
    Metric(
        "passage_steps",
        "steps from meeting the first obstacle to all birds past it (nan: some never are)",
        "steps",
        "lower",
    ),
    Metric(
        "stranded",
        "birds still short of the first obstacle's far edge when the run ends",
        "birds",
        "lower",
    ),
)
"""The obstacle course's metrics (``reproduce split``)."""

PAPER: dict[str, dict[str, dict[str, dict[str, float]]]] = {
    "follow": {
        "5000 steps": {
            "q": {"good_follows": 2539, "ideal_distance": 4773, "crashes": 134, "alignment": 24.1},
            "rules": {
                "good_follows": 2695,
                "ideal_distance": 2956,
                "crashes": 68,
                "alignment": 25.9,
            },
        }
    },
    "flock": {
        "3": {
            "q": {"cohesion": 22.01, "separation": 0.0, "alignment": 24.58},
            "rules": {"cohesion": 24.98, "separation": 0.0, "alignment": 20.37},
        },
        "16": {
            "q": {"cohesion": 54.768, "separation": 0.164, "alignment": 55.46},
            "rules": {"cohesion": 51.347, "separation": 0.258, "alignment": 42.680},
        },
    },
    "maze": {
        "train": {"q": {"total_reward": -3792.56}, "rules": {"total_reward": -592591.31}},
        "test": {"q": {"total_reward": -3870.33}, "rules": {"total_reward": -655115.11}},
    },
}
"""The paper's published figures, by experiment, then setting (a flock's size, a maze,
the follow run's length), policy (q: learned, rules) and metric: Figure 5 (follow,
5000 steps), Figures 6 and 7 (flocks of 3 and 16), Figure 8 (total reward averaged
over 20 runs of each maze). The reports set our numbers beside these."""

TASKS: dict[str, dict[str, Metric]] = {
    "follow": FOLLOW,
    "flock": FLOCK,
    "maze": MAZE,
    "split": SPLIT,
}


def descriptions(table: dict[str, Metric]) -> dict[str, str]:
    """name -> what it measures, with unit and direction (a task's metric table)."""
    return {name: m.meaning for name, m in table.items()}


def directions(table: dict[str, Metric]) -> dict[str, bool]:
    """name -> whether higher is better (for the winner between two policies)."""
    return {name: m.higher_is_better for name, m in table.items()}


def label(name: str, table: dict[str, Metric]) -> str:
    """A table row's name for ``name``: with its direction mark where ``table`` knows it."""
    return table[name].label if name in table else name


def markdown() -> str:
    """docs/metrics.md: every task's metrics, as this catalog has them."""
    lines = [
        "# The metrics",
        "",
        "Every metric boidlab reports, with its unit and which way is better (the mark "
        "beside it in the report's tables). " + LEGEND + " Generated from "
        "`boidlab.metrics.catalog` by `python -m boidlab.metrics.catalog`; a test keeps "
        "this page equal to it.",
        "",
    ]
    for task, table in TASKS.items():
        lines += [f"## {task}", "", "| metric | unit | better | what it measures |"]
        lines.append("|---|---|---|---|")
        for m in table.values():
            way = {"lower": "lower ↓", "higher": "higher ↑", "none": "-"}[m.better]
            lines.append(f"| `{m.name}` | {m.unit or '-'} | {way} | {m.description} |")
        lines.append("")
        if task in PAPER:
            lines += [f"The paper's figures ({task}):", "", "| setting | policy | metric | paper |"]
            lines.append("|---|---|---|---|")
            for setting, by_policy in PAPER[task].items():
                for policy, values in by_policy.items():
                    for name, value in values.items():
                        lines.append(f"| {setting} | {policy} | `{name}` | {value:g} |")
            lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(), end="")
