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
from boidlab.authors.protocol import AuthorsProtocol
from boidlab.core.errors import BoidlabError
from boidlab.io.atomic import write_text
from boidlab.io.folders import claim_folder
from boidlab.io.memo import training_cache
from boidlab.io.provenance import git_commit
from boidlab.metrics import catalog
from boidlab.reports.biology import biology_report, reproduce_biology
from boidlab.reports.deep import deep_report, reproduce_deep
from boidlab.reports.flock import flock_report, reproduce_flock
from boidlab.reports.follow import follow_report, reproduce_follow
from boidlab.reports.html import markdown_to_html
from boidlab.reports.maze import maze_report, reproduce_maze
from boidlab.reports.noise import noise_report, reproduce_noise
from boidlab.reports.split import reproduce_split, split_report

Reproduction = Callable[..., tuple[dict[str, Any], str]]

EXPERIMENTS: dict[str, Reproduction] = {
    "follow": reproduce_follow,
    "flock": reproduce_flock,
    "maze": reproduce_maze,
    "split": reproduce_split,
    "noise": reproduce_noise,
    "deep": reproduce_deep,
    "biology": reproduce_biology,
}
"""Experiments in report order."""

REPORTS: dict[str, Callable[[dict[str, Any], str], str]] = {
    "follow": follow_report,
    "flock": flock_report,
    "maze": maze_report,
    "split": split_report,
    "noise": noise_report,
    "deep": deep_report,
    "biology": biology_report,
}
"""Each experiment's report section from its results (and its folder's name)."""


def _torch_missing() -> str | None:
    from boidlab.policies.deep import torch_available

    return None if torch_available() else "PyTorch is not installed: pip install 'boidlab[deep]'"


OPTIONAL: dict[str, Callable[[], str | None]] = {"deep": _torch_missing}
"""Experiments that need an extra: name -> why it cannot run here (None when it can)."""

PROTOCOLS = ("boidlab", "authors")
"""boidlab's own protocol, and the authors' (:mod:`boidlab.authors`)."""
WITH_AUTHORS = ("follow", "flock", "maze")
"""The experiments the authors' protocol covers (the others are boidlab's own)."""


def protocols_of(name: str) -> tuple[str, ...]:
    """The protocols that ``--protocol name`` runs: boidlab, authors or both."""
    if name == "both":
        return PROTOCOLS
    if name not in PROTOCOLS:
        raise BoidlabError(f"unknown protocol {name!r}; valid protocols are authors, boidlab, both")
    return (name,)


def reproduce(
    names: Sequence[str],
    out: str | os.PathLike[str],
    *,
    seeds: int = 5,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
    command: str = "boidlab reproduce",
    protocol: str = "both",
    authors: AuthorsProtocol | None = None,
) -> dict[str, Any]:
    """Run the named experiments (all when empty) into ``out``; return their results.

    ``protocol``: ``boidlab``, ``authors`` or ``both`` (the authors' protocol covers
    follow, flock and maze; with ``authors`` alone the others are not run, and naming
    one is an error); ``authors``: that protocol's settings.

    Writes ``out/<experiment>/`` (results.json, figures, weights), and at the
    top ``out/results.json`` (the experiment's object, or ``{"experiments":
    {...}}`` for several), ``out/report.md`` and ``out/report.html`` (one
    self-contained page with the figures inlined).
    """
    protocols = protocols_of(protocol)
    chosen = list(dict.fromkeys(names)) or list(EXPERIMENTS)
    for name in chosen:
        if name not in EXPERIMENTS:
            raise BoidlabError(
                f"unknown experiment {name!r}; valid names are {', '.join(EXPERIMENTS)}"
            )
    if protocols == ("authors",):
        outside = [n for n in chosen if n not in WITH_AUTHORS]
        if names and outside:
            raise BoidlabError(
                f"the authors' protocol covers {', '.join(WITH_AUTHORS)}, not {outside[0]}"
            )
        chosen = [n for n in chosen if n in WITH_AUTHORS]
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
    with claim_folder(out) as folder:
        seed_list = list(range(seeds))
        results: dict[str, Any] = {}
        sections: list[str] = []
        started = time.perf_counter()
        with training_cache(folder / ".training-cache"):  # what one experiment trains, others reuse
            for name in chosen:
                t0 = time.perf_counter()
                extra: dict[str, Any] = {}
                if name in WITH_AUTHORS:
                    extra = {"protocols": protocols, "authors": authors}
                result, section = EXPERIMENTS[name](
                    folder / name, seed_list, full=full, workers=workers, progress=progress, **extra
                )
                result["wall_time_s"] = round(time.perf_counter() - t0, 2)
                write_text(folder / name / "results.json", json.dumps(result, indent=2) + "\n")
                results[name] = result
                sections.append(section)
        run = run_info(command, full, workers, time.perf_counter() - started, protocols)
        top = results[chosen[0]] if len(chosen) == 1 else {"experiments": results}
        top = {**top, "run": run}
        if skipped:
            top = {**top, "skipped": skipped}
        write_text(folder / "results.json", json.dumps(top, indent=2) + "\n")
        report = report_header(run, results, skipped) + "\n".join(sections) + "\n"
        write_text(folder / "report.md", report)
        write_text(folder / "report.html", markdown_to_html(report, folder))
        return top


def run_info(
    command: str, full: bool, workers: int, wall_time_s: float, protocols: Sequence[str]
) -> dict[str, Any]:
    """What made a reproduction: the command, when, with what, on what."""
    return {
        "command": command,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "boidlab": __version__,
        "git_commit": git_commit(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cores": os.cpu_count(),
        "workers": workers,
        "full": full,
        "protocols": list(protocols),
        "wall_time_s": round(wall_time_s, 1),
    }


def report_header(
    run: dict[str, Any], results: dict[str, Any], skipped: dict[str, str] | None = None
) -> str:
    """The report's title and opening paragraphs (``run``: :func:`run_info`)."""
    timings = ", ".join(f"{k} {v['wall_time_s']:.0f} s" for k, v in results.items())
    scale = "--full: longer runs" if run["full"] else "default, small scale"
    head = [
        "# boidlab: reproduction of the paper's experiments",
        "",
        f"Produced by `{run['command']}` ({scale}; protocols: {', '.join(run['protocols'])}) "
        f"on {run['date']} with boidlab {run['boidlab']}, Python {run['python']}, "
        f"NumPy {run['numpy']}, on {run['cores']} cores with {run['workers']} worker(s); "
        f"wall time {run['wall_time_s']:.0f} s ({timings}).",
        "",
        "Every number is a mean over seeds with its 95% interval in brackets (an "
        "expanded percentile bootstrap over the seeds, which never leaves the range of "
        "the seeds' values: docs/report.md); the paper reports single runs. A winner "
        "is named only where the two intervals do not overlap, and with fewer than 3 "
        "seeds no interval, winner or verdict is given. Each experiment the authors' "
        "protocol covers starts with the paper's figures beside it (their choices, "
        "ported: docs/paper.md) and beside boidlab's own protocol. Each metric's row "
        "says which way is better: " + catalog.LEGEND + " (docs/metrics.md: every "
        "metric, its unit and meaning). `results.json` beside this file holds every "
        "value and each seed's.",
        "",
    ]
    for name, why in (skipped or {}).items():
        head += [f"Skipped `{name}`: {why}.", ""]
    return "\n".join(head) + "\n"
