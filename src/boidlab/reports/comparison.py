"""The report's three-way table: the paper, the authors' protocol and boidlab's.

One row a metric and policy. Its columns: the paper's figure; the authors' protocol
(birds trained here as their code trains them, measured as it measures) with the
verdict on the paper's figure; the authors' published weights flown in our port of
their world, beside what their own code gave with them (a check of the port); and
boidlab's protocol, measured boidlab's way and the authors' way.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from boidlab.metrics.stats import Summary, format_summary

HEADER = (
    "| metric | policy | paper | authors' protocol | reproduces | authors' weights, "
    "this port | authors' code, measured | boidlab protocol | boidlab's birds, "
    "authors' measure |"
)


@dataclass(frozen=True)
class Row:
    """One row: the metric and policy shown, the paper's figure as printed (with a
    footnote mark), and the cells' summaries (None where the column has none)."""

    metric: str
    policy: str
    paper: float | None
    mark: str = ""
    authors: Summary | None = None
    verdict: str = "-"
    published: Summary | None = None
    measured: float | None = None
    boidlab: Summary | None = None
    boidlab_authors: Summary | None = None
    spec: str = ".3g"


def table(rows: list[Row]) -> list[str]:
    """The table's Markdown lines."""
    lines = [HEADER, "|" + "---|" * (HEADER.count("|") - 1)]
    for r in rows:

        def cell(s: Summary | None, r: Row = r) -> str:
            return "-" if s is None else format_summary(s, r.spec)

        paper = "-" if r.paper is None else f"{r.paper:g}{r.mark}"
        measured = "-" if r.measured is None else f"{r.measured:g}"
        lines.append(
            f"| {r.metric} | {r.policy} | {paper} | {cell(r.authors)} | {r.verdict} | "
            f"{cell(r.published)} | {measured} | {cell(r.boidlab)} | "
            f"{cell(r.boidlab_authors)} |"
        )
    return lines


def pick(tree: Mapping[str, Any] | None, *keys: str) -> Any:
    """``tree[k0][k1]...``, or None where a key is missing (a protocol not run)."""
    node: Any = tree
    for k in keys:
        if not isinstance(node, Mapping) or k not in node:
            return None
        node = node[k]
    return node


LEGEND = (
    "*authors' protocol*: birds trained here as the authors' code trains them, in a port "
    "of their world (their features, rewards, leader, starts, order of updates and "
    "rule birds; docs/paper.md), measured as their code measured, exploring at 0.2 where "
    "they did; *reproduces*: whether the paper's single run lies in the 95% interval "
    "that one more of our runs would fall in (Student's t over the seeds), widened by "
    "half a unit of the figure's last printed digit (*undecided* where our runs spread "
    "wider than the values themselves); *authors' weights, this port*: the weights "
    "the authors published, flown in the same port; *authors' code, measured*: what "
    "their own scripts gave with those weights (a check of the port); *boidlab "
    "protocol*: boidlab's own birds and definitions (greedy, every step, the leader "
    "counted); *boidlab's birds, authors' measure*: boidlab's birds flown as the authors "
    "evaluated theirs (exploring at 0.2 in follow and flock, greedy in the maze), "
    "measured by the authors' definitions."
)
