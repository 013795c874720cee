"""Mean and 95% interval over seeds (Student's t), the form every reported number takes."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypedDict

import numpy as np
from scipy import stats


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
    """'a' or 'b', whichever is better with 95% intervals apart, else 'tie'."""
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
    """'mean [lo, hi]' with each number formatted by ``spec`` (e.g. '.1f', '.3g')."""
    lo, hi = s["ci95"]
    return f"{format(s['mean'], spec)} [{format(lo, spec)}, {format(hi, spec)}]"
