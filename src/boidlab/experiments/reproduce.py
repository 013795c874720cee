"""``boidlab reproduce``: every experiment of the paper into one run folder and one report."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np

from boidlab import __version__
from boidlab.core.errors import BoidlabError
from boidlab.experiments.deep_reproduce import reproduce_deep
from boidlab.experiments.flock_reproduce import reproduce_flock
from boidlab.experiments.follow_reproduce import reproduce_follow
from boidlab.experiments.html import markdown_to_html
from boidlab.experiments.maze_reproduce import reproduce_maze
from boidlab.experiments.memo import training_cache
from boidlab.experiments.noise_reproduce import reproduce_noise
from boidlab.experiments.split_reproduce import reproduce_split
from boidlab.storage.atomic import ensure_writable_folder, write_text

Reproduction = Callable[..., tuple[dict[str, Any], str]]

EXPERIMENTS: dict[str, Reproduction] = {
    "follow": reproduce_follow,
    "flock": reproduce_flock,
    "maze": reproduce_maze,
    "split": reproduce_split,
    "noise": reproduce_noise,
    "deep": reproduce_deep,
}
"""Experiments in report order."""


def _torch_missing() -> str | None:
    from boidlab.policies.deep import torch_available

    return None if torch_available() else "PyTorch is not installed: pip install 'boidlab[deep]'"


OPTIONAL: dict[str, Callable[[], str | None]] = {"deep": _torch_missing}
"""Experiments that need an extra: name -> why it cannot run here (None when it can)."""


def reproduce(
    names: Sequence[str],
    out: str | os.PathLike[str],
    *,
    seeds: int = 5,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
    command: str = "boidlab reproduce",
) -> dict[str, Any]:
    """Run the named experiments (all when empty) into ``out``; return their results.

    Writes ``out/<experiment>/`` (results.json, figures, weights), and at the
    top ``out/results.json`` (the experiment's object, or ``{"experiments":
    {...}}`` for several), ``out/report.md`` and ``out/report.html`` (one
    self-contained page with the figures inlined).
    """
    chosen = list(names) or list(EXPERIMENTS)
    for name in chosen:
        if name not in EXPERIMENTS:
            raise BoidlabError(
                f"unknown experiment {name!r}; valid names are {', '.join(EXPERIMENTS)}"
            )
    skipped: dict[str, str] = {}
    for name, missing in OPTIONAL.items():
        why = missing() if name in chosen else None
        if why is not None:
            if names:  # asked for by name: say so and stop
                raise BoidlabError(f"boidlab reproduce {name} cannot run: {why}")
            skipped[name] = why
    chosen = [name for name in chosen if name not in skipped]
    if seeds < 1:
        raise BoidlabError(f"--seeds must be at least 1, got {seeds}")
    folder = ensure_writable_folder(out)
    seed_list = list(range(seeds))
    results: dict[str, Any] = {}
    sections: list[str] = []
    started = time.perf_counter()
    with training_cache(folder / ".training-cache"):  # what one experiment trains, others reuse
        for name in chosen:
            t0 = time.perf_counter()
            result, section = EXPERIMENTS[name](
                folder / name, seed_list, full=full, workers=workers, progress=progress
            )
            result["wall_time_s"] = round(time.perf_counter() - t0, 2)
            write_text(folder / name / "results.json", json.dumps(result, indent=2) + "\n")
            results[name] = result
            sections.append(section)
    total = time.perf_counter() - started
    top = results[chosen[0]] if len(chosen) == 1 else {"experiments": results}
    if skipped:
        top = {**top, "skipped": skipped}
    write_text(folder / "results.json", json.dumps(top, indent=2) + "\n")
    report = _report(sections, results, command, full, workers, total, skipped)
    write_text(folder / "report.md", report)
    write_text(folder / "report.html", markdown_to_html(report, folder))
    return top


def _report(
    sections: list[str],
    results: dict[str, Any],
    command: str,
    full: bool,
    workers: int,
    total: float,
    skipped: dict[str, str] | None = None,
) -> str:
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    timings = ", ".join(f"{k} {v['wall_time_s']:.0f} s" for k, v in results.items())
    head = [
        "# boidlab: reproduction of the paper's experiments",
        "",
        f"Produced by `{command}` ({'paper scale' if full else 'default, small scale'}) "
        f"on {stamp} with boidlab {__version__}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, on {os.cpu_count()} cores with {workers} worker(s); "
        f"wall time {total:.0f} s ({timings}).",
        "",
        "Every number is a mean over seeds with its 95% interval (Student's t) in "
        "brackets; the paper reports single runs. A winner is named only where the two "
        "intervals do not overlap. `results.json` beside this file holds every value "
        "and each seed's.",
        "",
    ]
    for name, why in (skipped or {}).items():
        head += [f"Skipped `{name}`: {why}.", ""]
    return "\n".join(head + sections) + "\n"
