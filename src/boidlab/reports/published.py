"""The committed run: ``docs/results.md`` and the README's headline table, made from a
run's ``results.json``, never typed by hand.

``python -m boidlab.reports.published RUN/results.json`` copies the run's results
to ``docs/results.json``, writes ``docs/results.md`` (the run's report, its figures left
in the run folder) and puts the headline table into ``README.md`` between its markers.
A test checks that the three agree.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from boidlab.io.atomic import write_text
from boidlab.metrics.stats import format_summary
from boidlab.reports import comparison

START = "<!-- headline: made by python -m boidlab.reports.published; do not edit -->"
END = "<!-- end of headline -->"

HEADLINE: tuple[tuple[str, str, tuple[str, ...], str, str], ...] = (
    ("follow", "ideal distance (steps of 5000)", ("ideal_distance",), ".0f", "higher"),
    ("follow", "crashes (steps of 5000)", ("crashes",), ".0f", "lower"),
    ("flock", "flock of 16: cohesion", ("16", "cohesion"), ".3g", "lower"),
    ("flock", "flock of 16: separation (pairs a step)", ("16", "separation"), ".3g", "lower"),
    ("flock", "flock of 16: alignment (degrees)", ("16", "alignment"), ".3g", "lower"),
    ("maze", "train maze: total reward", ("train", "total_reward"), ".4g", "higher"),
)
"""The headline rows: experiment, label, the path to the metric under the policy (the
flock's size first, the maze's name first), number format, which way is better."""


def experiments_of(top: dict[str, Any]) -> dict[str, Any]:
    """A run's results by experiment, whether it ran one or several."""
    if "experiments" in top:
        return dict(top["experiments"])
    return {top["experiment"]: top}


def _paper(result: dict[str, Any], path: tuple[str, ...], policy: str) -> float | None:
    paper = result["paper"]
    if len(path) == 1:
        return paper[policy].get(path[0])  # type: ignore[no-any-return]
    if result["experiment"] == "maze":
        return paper[path[0]][policy]  # type: ignore[no-any-return]
    return paper[path[0]][policy].get(path[1])  # type: ignore[no-any-return]


def _summary(node: Any, maze: bool, path: tuple[str, ...], policy: str) -> Any:
    """The summary at ``path`` for ``policy`` in a protocol's results ``node``."""
    if len(path) == 1:
        return comparison.pick(node, "policies", policy, path[0])
    return comparison.pick(node, "mazes" if maze else "sizes", path[0], policy, path[1])


def _verdict(result: dict[str, Any], path: tuple[str, ...], policy: str) -> Any:
    if len(path) == 1:
        return comparison.pick(result, "authors", "reproduces", policy, path[0], "verdict")
    return comparison.pick(result, "authors", "reproduces", path[0], policy, path[1], "verdict")


def headline_table(top: dict[str, Any]) -> str:
    """The README's headline: for each of :data:`HEADLINE`'s metrics and each policy,
    the paper's figure, the authors' protocol and its verdict, and boidlab's protocol."""
    runs = experiments_of(top)
    lines = [
        "| experiment | metric (better) | policy | paper | authors' protocol | reproduces "
        "| boidlab protocol |",
        "|---|---|---|---|---|---|---|",
    ]
    for experiment, label, path, spec, better in HEADLINE:
        result = runs.get(experiment)
        if result is None:
            continue
        maze = experiment == "maze"
        for policy, name in (("q", "learned"), ("rules", "rules")):
            paper = _paper(result, path, policy)
            shown = "-" if paper is None else f"{paper:g}"
            if experiment == "follow" and policy == "rules" and path == ("ideal_distance",):
                shown = "2956 (logged: 3956)"
            cells = [
                _summary(result.get("authors"), maze, path, policy),
                _summary(result, maze, path, policy),
            ]
            authors, ours = ("-" if c is None else format_summary(c, spec) for c in cells)
            lines.append(
                f"| {experiment} | {label} ({better}) | {name} | {shown} | {authors} | "
                f"{_verdict(result, path, policy) or '-'} | {ours} |"
            )
    return "\n".join(lines)


_FIGURE = re.compile(r"^!\[([^\]]*)\]\(([^)]+)\)$")


def results_page(top: dict[str, Any]) -> str:
    """The report of the run ``top`` (its ``results.json``), figures left in its folder."""
    from boidlab.reports.reproduce import REPORTS, report_header

    runs = experiments_of(top)
    text = report_header(top["run"], runs, top.get("skipped"))
    text += "\n".join(REPORTS[name](result, name) for name, result in runs.items()) + "\n"
    out = []
    for line in text.splitlines():
        found = _FIGURE.match(line.strip())
        out.append(f"*Figure in the run folder: `{found.group(2)}`.*" if found else line)
    return "\n".join(out) + "\n"


def with_headline(readme: str, table: str) -> str:
    """``readme`` with its headline block (between the markers) replaced by ``table``."""
    if START not in readme or END not in readme:
        raise ValueError("README.md has no headline markers")
    before, rest = readme.split(START, 1)
    _, after = rest.split(END, 1)
    return f"{before}{START}\n{table}\n{END}{after}"


def publish(results: Path, root: Path) -> None:
    """Write ``docs/results.json``, ``docs/results.md`` and the README's headline under
    ``root`` from a run's ``results.json``."""
    top = json.loads(results.read_text(encoding="utf-8"))
    write_text(root / "docs" / "results.json", json.dumps(top, separators=(",", ":")) + "\n")
    write_text(root / "docs" / "results.md", results_page(top))
    readme = root / "README.md"
    write_text(readme, with_headline(readme.read_text(encoding="utf-8"), headline_table(top)))


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m boidlab.reports.published RESULTS.json [ROOT]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not 1 <= len(args) <= 2:
        print("usage: python -m boidlab.reports.published RUN/results.json [REPO]")
        return 2
    publish(Path(args[0]), Path(args[1] if len(args) > 1 else "."))
    return 0


if __name__ == "__main__":
    sys.exit(main())
