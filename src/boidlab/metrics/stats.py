"""Mean and 95% interval over seeds, the form every reported number takes, and the two
judgements made from them: which of two policies wins, and whether a published single
run is reproduced.

The interval of a mean is an *expanded percentile bootstrap* (Hesterberg 2015, "What
teachers should know about the bootstrap", The American Statistician 69:371): the
percentiles of the means of resampled seeds, taken at the tails a Student's t with n - 1
degrees of freedom would give, widened by sqrt(n / (n - 1)). Resampled means never
leave the range of the seeds' values, so a count or a distance never gets an interval
below zero and a skewed or bimodal spread is not forced into a symmetric one; the
expansion keeps the coverage of a t-interval at 3 to 10 seeds, where the plain
percentile interval is too narrow. The resampling is seeded: the same values give the
same interval."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

import numpy as np
from scipy import stats

MIN_SEEDS = 3
"""Fewer seeds than this give no interval in a table, no winner and no verdict."""
INTERVAL_METHOD = "expanded percentile bootstrap over seeds"
"""How :func:`summarize` takes its interval, as the reports name it."""
RESAMPLES = 20_000
"""Bootstrap resamples of the seeds per interval."""
RESAMPLING_SEED = 2015
"""The resampling's seed (fixed: an interval depends on the values alone)."""


class Summary(TypedDict):
    """A metric over seeds: mean, 95% interval [lo, hi] and the per-seed values."""

    mean: float
    ci95: list[float]
    per_seed: list[float]


def bootstrap_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float]:
    """The expanded percentile bootstrap interval of the mean of ``values`` (see the
    module's text): inside [min, max] of the values, a point when they are all equal."""
    x = np.asarray(values, dtype=np.float64)
    n = x.size
    if n < 2 or np.all(x == x[0]):
        m = float(x.mean())
        return m, m
    rng = np.random.default_rng(RESAMPLING_SEED)
    means = x[rng.integers(0, n, size=(RESAMPLES, n))].mean(axis=1)
    t = stats.t.ppf(0.5 + level / 2, n - 1) * np.sqrt(n / (n - 1))
    tail = float(stats.norm.cdf(-t))
    lo, hi = np.quantile(means, [tail, 1.0 - tail])
    return float(lo), float(hi)


def summarize(values: Sequence[float]) -> Summary:
    """Mean and 95% interval (:func:`bootstrap_interval`) of ``values`` (one per seed).

    With one seed (or identical values) the interval collapses onto the mean.
    """
    x = np.asarray(values, dtype=np.float64)
    lo, hi = bootstrap_interval(x)
    return {"mean": float(x.mean()), "ci95": [lo, hi], "per_seed": x.tolist()}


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
