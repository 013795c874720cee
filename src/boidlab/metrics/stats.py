"""Mean and 95% interval over seeds (Student's t), the form every reported number takes,
and the two judgements made from them: which of two policies wins, and whether a
published single run is reproduced."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

import numpy as np
from scipy import stats

MIN_SEEDS = 3
"""Fewer seeds than this give no interval in a table, no winner and no verdict."""


class Summary(TypedDict):
    """A metric over seeds: mean, 95% interval [lo, hi] and the per-seed values."""

    mean: float
    ci95: list[float]
    per_seed: list[float]


def summarize(values: Sequence[float]) -> Summary:
    """Mean and two-sided 95% t-interval of ``values`` (one per seed).

    With one seed (or identical values) the interval collapses onto the mean.
    """
    x = np.asarray(values, dtype=np.float64)
    mean = float(x.mean())
    if x.size < 2 or np.all(x == x[0]):
        half = 0.0
    else:
        half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))
    return {"mean": mean, "ci95": [mean - half, mean + half], "per_seed": x.tolist()}


def verdict(a: Summary, b: Summary, higher_is_better: bool) -> str:
    """'a' or 'b', whichever is better with 95% intervals apart, else 'tie'; 'few' when
    either has fewer than :data:`MIN_SEEDS` seeds (no winner is named)."""
    if min(len(a["per_seed"]), len(b["per_seed"])) < MIN_SEEDS:
        return "few"
    a_lo, a_hi = a["ci95"]
    b_lo, b_hi = b["ci95"]
    if a_hi < b_lo:
        a_is_lower = True
    elif b_hi < a_lo:
        a_is_lower = False
    else:
        return "tie"
    return "a" if a_is_lower != higher_is_better else "b"


def format_summary(s: Summary, spec: str) -> str:
    """'mean [lo, hi]' with each number formatted by ``spec`` (e.g. '.1f', '.3g'); the
    mean alone with fewer than :data:`MIN_SEEDS` seeds."""
    if len(s["per_seed"]) < MIN_SEEDS:
        return format(s["mean"], spec)
    lo, hi = s["ci95"]
    return f"{format(s['mean'], spec)} [{format(lo, spec)}, {format(hi, spec)}]"


def prediction_interval(values: Sequence[float]) -> tuple[float, float]:
    """The 95% interval in which one more run's value falls, from runs ``values``
    (Student's t: mean +- t s sqrt(1 + 1 / n)); a point when they are all equal."""
    x = np.asarray(values, dtype=np.float64)
    mean = float(x.mean())
    if x.size < 2 or np.all(x == x[0]):
        return mean, mean
    half = float(stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) * np.sqrt(1 + 1 / x.size))
    return mean - half, mean + half


def printed_unit(published: float) -> float:
    """The unit of the last digit a published figure is printed with: 4773 -> 1, 24.1 ->
    0.1, 0.0 -> 0.1, 54.768 -> 0.001 (a whole number given as an int, any other figure
    as the float it is printed as). The figure stands for the values that round to it,
    within half of that unit."""
    if isinstance(published, int):
        return 1.0
    text = repr(float(published))
    if "e" in text:
        return 10.0 ** int(text.split("e")[1])
    return 10.0 ** -len(text.split(".")[1])


def reproduces(s: Summary, published: float) -> str:
    """Whether a published single run's ``published`` value is one our runs would give.

    The 95% :func:`prediction_interval` of one more run, widened by half the figure's
    :func:`printed_unit` (the rounding of the print): 'yes' when the figure lies in it,
    'no' when not, 'undecided' when it lies in it only because the runs spread wider
    than the values themselves (the interval's half-width above the larger of the
    mean's and the figure's size and the rounding), '-' with fewer than
    :data:`MIN_SEEDS` seeds.
    """
    if len(s["per_seed"]) < MIN_SEEDS:
        return "-"
    lo, hi = prediction_interval(s["per_seed"])
    rounding = printed_unit(published) / 2
    if not lo - rounding <= published <= hi + rounding:
        return "no"
    half = (hi - lo) / 2
    return "yes" if half <= max(abs(s["mean"]), abs(published), rounding) else "undecided"
