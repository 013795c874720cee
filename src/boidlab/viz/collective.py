"""Figures of ``boidlab reproduce biology``: the classic models' curves, with a band over
seeds (the 95% interval of the mean) and every seed's value as a dot."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from boidlab.viz.plots import _pyplot, _save, legend_below


def _band(ax: Any, x: Sequence[float], summaries: Sequence[Mapping[str, Any]], **kw: Any) -> None:
    """Mean line, 95% band and per-seed dots of one curve."""
    x = np.asarray(x, dtype=np.float64)
    mean = np.array([s["mean"] for s in summaries])
    lo = np.array([s["ci95"][0] for s in summaries])
    hi = np.array([s["ci95"][1] for s in summaries])
    (line,) = ax.plot(x, mean, marker="o", ms=3, lw=1.4, **kw)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    for xi, s in zip(x, summaries, strict=True):
        ax.plot(
            [xi] * len(s["per_seed"]), s["per_seed"], ".", color=line.get_color(), ms=2, alpha=0.6
        )


def plot_vicsek(
    path: str | os.PathLike[str],
    noise: Sequence[float],
    by_size: Mapping[int, Sequence[Mapping[str, Any]]],
    density: Sequence[float],
    by_density: Sequence[Mapping[str, Any]],
    density_noise: float,
    box_density: float,
) -> None:
    """Vicsek's Figure 2: the order parameter against noise for several N at one
    density, and against density at one noise."""
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for n, curve in by_size.items():
        _band(a, noise, curve, label=f"N = {n}")
    a.set_xlabel("noise amplitude eta (radians)")
    a.set_ylabel("order parameter v_a (1 = aligned)")
    a.set_title(f"order against noise, density {box_density:g} per unit area")
    a.set_ylim(0, 1.02)
    legend_below(fig, a)
    a.grid(alpha=0.3)
    _band(b, density, by_density, color="C3")
    b.set_xscale("log")
    b.set_xlabel("density (birds per unit area, r = 1)")
    b.set_ylabel("order parameter v_a")
    b.set_title(f"order against density, eta = {density_noise:g}")
    b.set_ylim(0, 1.02)
    b.grid(alpha=0.3)
    _save(fig, path)


def plot_couzin(
    path: str | os.PathLike[str],
    widths: Sequence[float],
    increasing: Mapping[str, Sequence[Mapping[str, Any]]],
    decreasing: Mapping[str, Sequence[Mapping[str, Any]]],
) -> None:
    """Couzin's hysteresis: polarization and milling of the largest group against the
    orientation zone's width, swept up from a swarm and back down from a parallel group."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    names = {"polarization": "polarization P (1 = parallel)", "milling": "milling m (1 = mill)"}
    for ax, (metric, label) in zip(axes, names.items(), strict=True):
        _band(ax, widths, increasing[metric], label="width increasing", color="C0")
        _band(ax, widths, decreasing[metric], label="width decreasing", color="C1", ls="--")
        ax.set_xlabel("width of the orientation zone, delta r_o (repulsion radii)")
        ax.set_ylabel(label)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    legend_below(fig, axes[0])
    fig.suptitle("Couzin's model in 2D: the state depends on where the width came from")
    _save(fig, path)


def plot_density_test(
    path: str | os.PathLike[str], panels: Mapping[str, Mapping[str, Any]]
) -> None:
    """The metric-against-topological test, one panel per model: the share of birds in
    the largest group after the flight, against the birds' spacing after the spread.

    panels: title (with the length unit in brackets) -> the test's results (``spacing``,
    ``largest_group_share`` per interaction, ``reach``)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for ax, (title, test) in zip(axes[0], panels.items(), strict=True):
        unit = title[title.find("(") + 1 : title.rfind(")")] if "(" in title else "length"
        for i, (label, curve) in enumerate(test["largest_group_share"].items()):
            _band(ax, test["spacing"], curve, label=label, color=f"C{i}")
        ax.axvline(test["reach"], color="grey", lw=0.8, ls=":")
        ax.text(test["reach"], 0.03, " metric reach", color="grey", fontsize="small")
        ax.set_xscale("log")
        ax.set_xlabel(f"mean nearest-neighbour spacing after the spread ({unit})")
        ax.set_ylabel("share of birds in the largest group")
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2, fontsize="small")
        ax.set_title(f"{title.split(' (')[0]}, {test['size']} birds")
    fig.suptitle("a flock spread out at once: metric against topological interaction")
    _save(fig, path)


def plot_correlations(
    path: str | os.PathLike[str],
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    lengths: Mapping[str, tuple[Sequence[float], Sequence[float]]],
) -> None:
    """Cavagna's connected velocity correlation C(r/L) per model, and the correlation
    length against the flock's size."""
    plt = _pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    for i, (label, (r, c)) in enumerate(curves.items()):
        a.plot(r, c, label=label, color=f"C{i}", lw=1.2)
    a.axhline(0, color="grey", lw=0.8)
    a.set_xlabel("distance / flock size L")
    a.set_ylabel("connected correlation C(r)")
    a.grid(alpha=0.3)
    legend_below(fig, a)
    for i, (label, (size, xi)) in enumerate(lengths.items()):
        b.plot(size, xi, "o-", label=label, color=f"C{i}", ms=4)
    b.set_xlabel("flock size L (the model's length unit)")
    b.set_ylabel("correlation length xi")
    b.set_xscale("log")
    b.set_yscale("log")
    b.grid(alpha=0.3)
    fig.suptitle("velocity fluctuations: how far they are correlated (largest flock, seed 0)")
    _save(fig, path)


def plot_group_snapshots(
    path: str | os.PathLike[str],
    panels: Sequence[tuple[str, np.ndarray, np.ndarray]],
    unit: str = "repulsion radii",
) -> None:
    """Groups of a model drawn as short arrows along their headings, each panel framed on
    its group (the median bird, to the 95th percentile of the distances from it, so that
    a straggler does not shrink the group to a dot).

    panels: (title, positions (N, 2), headings (N,) degrees, boidlab's convention).
    """
    from boidlab.core.geometry import heading_vectors

    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2), squeeze=False)
    for ax, (title, pos, head) in zip(axes.flat, panels, strict=True):
        centre = np.median(pos, axis=0)
        reach = float(np.percentile(np.linalg.norm(pos - centre, axis=1), 95)) * 1.25 + 1.0
        u = heading_vectors(head)
        ax.quiver(
            pos[:, 0], pos[:, 1], u[:, 0], u[:, 1], angles="xy", scale_units="xy",
            scale=1.0 / (0.08 * reach), width=0.006, color="C0",
        )  # fmt: skip
        ax.set_xlim(centre[0] - reach, centre[0] + reach)
        ax.set_ylim(centre[1] + reach, centre[1] - reach)  # y grows to the south
        ax.set_aspect("equal")
        ax.set_title(title, fontsize="medium")
        ax.set_xlabel(f"x ({unit})")
        ax.set_ylabel(f"y ({unit})")
        ax.grid(alpha=0.3)
    _save(fig, path)
