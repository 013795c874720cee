"""Every task boidlab knows, by name: the one list the command line, the sweeps, the
viewer and the API read (:class:`boidlab.tasks.spec.TaskSpec`)."""

from __future__ import annotations

from boidlab.core.errors import ConfigError
from boidlab.tasks import flock, follow, leaderless, maze, split
from boidlab.tasks.spec import TaskSpec

TASKS: dict[str, TaskSpec] = {
    spec.name: spec for spec in (follow.SPEC, flock.SPEC, maze.SPEC, split.SPEC, leaderless.SPEC)
}
"""The tasks by name, in the order the help lists them."""


def get_task(name: str) -> TaskSpec:
    """The task called ``name``; an unknown name is a ConfigError listing the valid ones."""
    if name not in TASKS:
        raise ConfigError(f"unknown task {name!r}; the tasks are {', '.join(TASKS)}")
    return TASKS[name]
