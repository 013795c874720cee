"""Report figures, drawn with matplotlib's Agg backend and written atomically."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from boidlab.core.errors import BoidlabError
from boidlab.core.geometry import heading_vectors
from boidlab.io.atomic import atomic_path
from boidlab.metrics.stats import MIN_SEEDS


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | os.PathLike[str]) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    _pyplot().close(fig)


POLICY_COLOURS = {
    "learned": "tab:blue",
    "learned eps 0.2": "tab:cyan",
    "learned flock-v2": "tab:purple",
    "learned follow-v1": "tab:purple",
    "learned flock-v3": "tab:green",
    "flock-v3": "tab:green",
    "learned under noise": "tab:cyan",
    "flock-v3 under noise": "tab:olive",
    "learned flock-v4": "tab:pink",
    "flock-v4": "tab:pink",
    "flock-v4 under noise": "darkmagenta",
    "learned flock-v5": "black",
    "flock-v5": "black",
    "flock-v5 under noise": "darkgoldenrod",
    "flock-v5 tracking": "teal",
    "flock-v5 tracking under noise": "darkred",
    "learned flock-v6": "navy",
    "flock-v6": "navy",
    "flock-v6 under noise": "olive",
    "flock-v6 tracking": "mediumvioletred",
    "flock-v6 tracking under noise": "saddlebrown",
    "learned flock-v7": "crimson",
    "flock-v7": "crimson",
    "flock-v7 under noise": "salmon",
    "flock-v7 tracking": "deepskyblue",
    "flock-v7 tracking under noise": "darkslategray",
    "learned flock-v8": "darkgreen",
    "flock-v8": "darkgreen",
    "flock-v8 under noise": "yellowgreen",
    "flock-v8 tracking": "lightseagreen",
    "learned flock-v9": "indigo",
    "flock-v9": "indigo",
    "flock-v9 tracking": "mediumblue",
    "learned flock-sight-v4": "tab:olive",
    "learned flock-sight-v7": "crimson",
    "learned flock-sight-v8": "darkgreen",
    "learned flock-sight-v9": "darkviolet",
    "learned flock-sight-v10": "deeppink",
    "learned flock-sight-v11": "darkcyan",
    "learned flock-sight-v12": "indigo",
    "learned, the text read literally": "tab:brown",
    "rules": "tab:orange",
    "rules tracking": "gold",
    "rules-walls": "tab:red",
    "random": "tab:gray",
}
"""One colour per policy, by the name a figure's legend gives it, the same in every
figure; a name not here takes the next of matplotlib's cycle."""


def policy_colour(label: str, k: int) -> str:
    """The colour of the policy called ``label`` (the ``k``-th of its figure)."""
    for name, colour in POLICY_COLOURS.items():
        if label == name or label.startswith(name + " ("):
            return colour
    return f"C{k % 10}"


def legend_outside(ax: Any, **kwargs: Any) -> Any:
    """The axes' legend to the right of them, clear of the data."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", **kwargs)


def legend_below(fig: Any, ax: Any) -> Any:
    """``ax``'s legend as the figure's, in a row under the panels, clear of the data."""
    handles, labels = ax.get_legend_handles_labels()
    return fig.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=min(len(labels), 4) or 1,
        fontsize="small",
    )


def plot_learning_curves(
    path: str | os.PathLike[str],
    curves: Mapping[str, NDArray[np.float64]],
    title: str = "Learning curves",
    ylabel: str = "total reward per episode",
    stages: Mapping[str, float] | None = None,
) -> None:
    """One line per label: the mean over seeds, with a band from the lowest to the highest.

    curves: label -> (K seeds, E episodes); stages: name -> the episode a stage of the
    curriculum begins at, drawn as a dotted line (a curve shorter than the others has
    no later stage).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for k, (label, values) in enumerate(curves.items()):
        v = np.atleast_2d(values)
        x = np.arange(1, v.shape[1] + 1)
        mean = v.mean(axis=0)
        colour = policy_colour(label, k)
        ax.plot(x, mean, label=f"{label} (mean of {v.shape[0]} seeds)", color=colour)
        ax.fill_between(x, v.min(axis=0), v.max(axis=0), color=colour, alpha=0.15)
    for name, episode in (stages or {}).items():
        ax.axvline(episode + 0.5, color="0.35", ls=":", lw=1.2)
        ax.text(episode + 0.5, 1.0, f" {name}", va="bottom", fontsize="small",
                transform=ax.get_xaxis_transform())  # fmt: skip
    ax.set_xlabel("training episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title, pad=14)
    ax.grid(alpha=0.3)
    legend_outside(ax)
    _save(fig, path)


def plot_single_curve(
    path: str | os.PathLike[str], rewards: NDArray[np.float64], td: NDArray[np.float64]
) -> None:
    """A training run's total reward and mean |TD error| per episode, one above the other."""
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    x = np.arange(1, len(rewards) + 1)
    top.plot(x, rewards)
    top.set_ylabel("total reward")
    bottom.plot(x, td, color="tab:red")
    bottom.set_ylabel("mean |TD error|")
    bottom.set_xlabel("episode")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.set_title("Training")
    _save(fig, path)


def plot_time_series(
    path: str | os.PathLike[str],
    series: Mapping[str, NDArray[np.float64]],
    ylabel: str,
    title: str,
    band: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> None:
    """Per-step values of one quantity for several policies; ``band`` shades a range."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.5))
    if band is not None:
        ax.axhspan(*band, color="tab:green", alpha=0.12, label="ideal band")
    n = len(series)
    for k, (label, values) in enumerate(series.items()):
        # the first series drawn on top, thicker: no later line hides it
        ax.plot(
            np.arange(1, len(values) + 1),
            values,
            label=label,
            color=policy_colour(label, k),
            lw=1.6 if k == 0 else 0.9,
            alpha=1.0 if k == 0 else 0.8,
            zorder=n - k + 2,
        )
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("step")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    legend_outside(ax)
    _save(fig, path)


def plot_metric_panels(
    path: str | os.PathLike[str],
    panels: Mapping[str, Mapping[str, NDArray[np.float64]]],
    title: str,
    units: Mapping[str, str] | None = None,
    references: Mapping[str, Mapping[str, float]] | None = None,
) -> None:
    """One panel per metric, one line per policy: panels[metric][label] = (T,); units:
    metric -> its unit, on its axis; references: metric -> label -> a published value,
    drawn as a dashed line in that policy's colour. A quantity that takes few values (a count of
    crashes in a flock of 3) and switches often is drawn as its running mean over 50
    steps, so that it reads as a rate rather than a barcode."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.4 * len(panels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (metric, series) in zip(axes, panels.items(), strict=True):
        smoothed = False
        for k, (label, values) in enumerate(series.items()):
            v = np.asarray(values, dtype=np.float64)
            few = np.unique(v[np.isfinite(v)]).size <= 4
            if few and v.size > 100 and np.count_nonzero(np.diff(v)) > 0.05 * v.size:
                window = np.ones(50)  # a running mean, as wide at the ends as it can be
                v = np.convolve(v, window, "same") / np.convolve(np.ones_like(v), window, "same")
                smoothed = True
            ax.plot(np.arange(1, v.size + 1), v, label=label, lw=0.9,
                    color=policy_colour(label, k))  # fmt: skip
        for k, (label, value) in enumerate((references or {}).get(metric, {}).items()):
            ax.axhline(value, color=policy_colour(label, k), ls="--", lw=1.0,
                       label=f"paper: {label}")  # fmt: skip
        unit = (units or {}).get(metric, "")
        name = f"{metric}{' (mean of 50 steps)' if smoothed else ''}"
        ax.set_ylabel(f"{name}\n({unit})" if unit else name, fontsize="small")
        ax.grid(alpha=0.3)
    legend_outside(axes[0])
    axes[0].set_title(title)
    axes[-1].set_xlabel("step")
    _save(fig, path)


def plot_snapshots(
    path: str | os.PathLike[str],
    panels: list[tuple[str, NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]],
    columns: int = 2,
) -> None:
    """Flocks drawn as arrows along their headings, the leader in red.

    panels: (title, positions (N, 2), headings (N,) degrees, is_leader (N,)); a title
    that starts with a policy's name ("learned, ...", "rules, ...") draws its birds in
    that policy's colour. The y axis points down, as on the authors' screen.
    """
    plt = _pyplot()
    rows = -(-len(panels) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(5 * columns, 4 * rows), squeeze=False)
    for k, (ax, (title, pos, head, leader)) in enumerate(zip(axes.flat, panels, strict=False)):
        # the birds in their policy's colour (the title's first words name it)
        _draw_flock(ax, pos, head, leader, title, colour=policy_colour(title.split(",")[0], k))
        ax.set_xlabel("x (world units)")
        ax.set_ylabel("y (world units, down)")
    for ax in list(axes.flat)[len(panels) :]:
        ax.axis("off")
    fig.tight_layout()
    _save(fig, path)


def plot_mazes(
    path: str | os.PathLike[str],
    panels: list[tuple[str, Any, NDArray[np.float64], Mapping[str, NDArray[np.float64]]]],
) -> None:
    """Each maze with its planned path and trajectories (like the paper's Figure 10).

    panels: (title, maze, waypoints (K, 2), label -> trajectory (T, 2)); the
    label ``leader`` is drawn in red.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.4), squeeze=False)
    for ax, (title, maze, waypoints, tracks) in zip(axes[0], panels, strict=True):
        width, height = maze.size
        ax.imshow(
            maze.walls,
            cmap="Greys",
            extent=(0, width, height, 0),
            interpolation="nearest",
            vmin=0,
            vmax=1.4,
        )
        ax.plot(
            waypoints[:, 0], waypoints[:, 1], "--", color="tab:green", lw=1.5, label="planned path"
        )
        for k, (label, xy) in enumerate(tracks.items()):
            style = {"color": "tab:red", "lw": 2.0} if label == "leader" else {"lw": 1.0}
            style.setdefault("color", policy_colour(label, k))
            ax.plot(xy[:, 0], xy[:, 1], label=label, alpha=0.9, **style)
        for cell, mark in ((maze.start, "S"), (maze.goal, "G")):
            x, y = maze.centre(cell)
            ax.text(
                x, y, mark, ha="center", va="center", fontsize=12, weight="bold", color="tab:blue"
            )
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize="small")
        ax.set_xlabel("x (world units)")
        ax.set_ylabel("y (world units, down)")
    legend_outside(axes[0][-1])
    _save(fig, path)


GIF_SIZE = (8.0, 6.0)
GIF_DPI = 80
"""A GIF's figure size (inches) and resolution: 640 x 480 pixels."""


def flock_zoom(positions: NDArray[np.float64]) -> float:
    """Half the side of the view that follows a flock through frames (T, N, 2): the
    spread most frames have (the 75th percentile of each frame's), so that the zoom
    stays fixed while a straggler or a split does not shrink the flock to a dot."""
    centre = np.median(positions, axis=1, keepdims=True)
    spread = 1.3 * np.quantile(np.abs(positions - centre), 0.9, axis=(1, 2)) + 40.0
    return max(100.0, float(np.quantile(spread, 0.75)))


def animate_flock(
    path: str | os.PathLike[str],
    positions: NDArray[np.float64],
    headings: NDArray[np.float64],
    is_leader: NDArray[np.bool_],
    title: str,
    fps: int = 12,
    obstacles: tuple[tuple[float, float, float], ...] = (),
    field: tuple[float, float, float, float] | None = None,
    steps: NDArray[np.int64] | None = None,
) -> None:
    """A GIF of a flock (T frames), 640 x 480: arrows along the headings, the leader in
    red. The view follows the flock's centre at one fixed zoom (:func:`flock_zoom`), or
    shows the whole ``field`` (x0, x1, y0, y1) in every frame.

    positions: (T, N, 2); headings: (T, N) degrees; obstacles: discs (x, y, radius)
    drawn in grey; steps: the step number of each frame (default 1, 2, ...). Drawn with
    matplotlib and written by Pillow, so it needs nothing beyond the core install.
    """
    from PIL import Image

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=GIF_SIZE, dpi=GIF_DPI)
    for x, y, r in obstacles:
        ax.add_patch(plt.Circle((x, y), r, color="0.6", zorder=0))
    numbers = np.arange(1, positions.shape[0] + 1) if steps is None else np.asarray(steps)
    half = flock_zoom(positions)
    ax.set_xlabel("x (world units)")
    ax.set_ylabel("y (world units, down)")
    arrows = _draw_flock(ax, positions[0], headings[0], is_leader, f"{title}, step 1", half=half)
    frames = []
    for t in range(positions.shape[0]):
        # The arrows move, the view follows the flock; one draw a frame, read off the canvas.
        _draw_flock(
            ax,
            positions[t],
            headings[t],
            is_leader,
            f"{title}, step {numbers[t]}",
            arrows,
            half=half,
        )
        if field is not None:
            ax.set_xlim(field[0], field[1])
            ax.set_ylim(field[3], field[2])
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB"))
    plt.close(fig)
    write_frames(path, frames, fps)


def require_video() -> None:
    """Refuse, in one sentence, an MP4 where imageio-ffmpeg is missing (before any frame
    is drawn)."""
    try:
        import imageio.v3  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise BoidlabError(
            "mp4 recordings need imageio-ffmpeg: pip install 'boidlab[video]'"
        ) from None


def write_frames(path: str | os.PathLike[str], frames: Sequence[Any], fps: int) -> None:
    """Write frames (PIL images or (H, W, 3) arrays) as a GIF (Pillow) or, for a ``.mp4``
    path, a video (imageio with imageio-ffmpeg: ``boidlab[video]``), atomically."""
    from PIL import Image

    if str(path).lower().endswith(".mp4"):
        require_video()
        import imageio.v3 as iio

        stack = np.stack([np.asarray(f) for f in frames])
        pad_h, pad_w = (-stack.shape[1]) % 16, (-stack.shape[2]) % 16  # codecs want x16
        stack = np.pad(stack, ((0, 0), (0, pad_h), (0, pad_w), (0, 0)), mode="edge")
        with atomic_path(path) as tmp:
            iio.imwrite(tmp, stack, extension=".mp4", fps=fps, codec="libx264")
        return
    images = [f if isinstance(f, Image.Image) else Image.fromarray(np.asarray(f)) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=int(1000 / fps),
            loop=0,
        )


def _draw_flock(
    ax: Any,
    pos: NDArray[np.float64],
    head: NDArray[np.float64],
    leader: NDArray[np.bool_],
    title: str,
    arrows: list[Any] | None = None,
    half: float | None = None,
    colour: str = "tab:blue",
) -> list[Any]:
    """Arrows along the headings (the leader red), framed on the flock, y axis down;
    ``arrows``: the ones an earlier call drew, moved instead of drawn anew; ``half``:
    half the view's side (default: this flock's own spread). Returns the arrows."""
    v = heading_vectors(head)
    masks = (~leader, leader)
    if arrows is None:
        arrows = [
            ax.quiver(
                pos[mask, 0],
                pos[mask, 1],
                v[mask, 0],
                v[mask, 1],
                color=colour,
                angles="xy",
                scale=scale,
                width=width,
            )
            for mask, colour, scale, width in zip(
                masks, (colour, "tab:red"), (25, 18), (0.006, 0.01), strict=True
            )
        ]
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    else:
        for quiver, mask in zip(arrows, masks, strict=True):
            quiver.set_offsets(pos[mask])
            quiver.set_UVC(v[mask, 0], v[mask, 1])
    centre = np.median(pos, axis=0)
    if half is None:
        half = max(100.0, 1.3 * float(np.quantile(np.abs(pos - centre), 0.9)) + 40)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] + half, centre[1] - half)
    ax.set_title(title, fontsize="small")
    return arrows


def plot_sweep(path: str | os.PathLike[str], result: Mapping[str, Any]) -> None:
    """The sweep's main metric against each swept setting: one panel per setting, each
    setting's mean over seeds with its 95% interval and every seed's value as a dot (the
    other settings as colours). A numeric setting's points are joined by lines; a
    categorical one's (a policy's name) stand side by side, one group per value, with
    no line between categories."""
    plt = _pyplot()
    swept, metric = list(result["swept"]), result["metric"]
    fig, axes = plt.subplots(1, len(swept), figsize=(5.0 * len(swept), 3.8), squeeze=False)
    for ax, name in zip(axes[0], swept, strict=True):
        values = sorted({json_key(e["setting"][name]) for e in result["summary"]})
        numeric = all(v[0] == 0 for v in values)
        others = [n for n in swept if n != name]
        lines: dict[str, list[tuple[int, Any]]] = {}
        for entry in result["summary"]:
            label = ", ".join(f"{n}={entry['setting'][n]}" for n in others) or metric
            lines.setdefault(label, []).append(
                (values.index(json_key(entry["setting"][name])), entry)
            )
        width = 0.6 / max(len(lines), 1)  # categorical groups: each line its own offset
        for k, (label, points) in enumerate(lines.items()):
            points.sort(key=lambda p: p[0])
            shift = 0.0 if numeric else (k - (len(lines) - 1) / 2) * width
            xs, means, lo, hi = [], [], [], []
            for x, entry in points:
                s = (entry["metrics"] or {}).get(metric)
                if s is None:
                    continue
                xs.append(x + shift)
                means.append(s["mean"])
                few = len(s["per_seed"]) < MIN_SEEDS  # no interval to draw
                lo.append(0.0 if few else s["mean"] - s["ci95"][0])
                hi.append(0.0 if few else s["ci95"][1] - s["mean"])
            bar = ax.errorbar(
                xs,
                means,
                yerr=[lo, hi],
                marker="o",
                capsize=3,
                label=label,
                linestyle="-" if numeric else "none",
            )
            for x, entry in points:  # every seed, so that a spread of two clusters shows
                s = (entry["metrics"] or {}).get(metric)
                if s is not None:
                    ax.scatter(
                        np.full(len(s["per_seed"]), x + shift),
                        s["per_seed"],
                        s=8,
                        color=bar[0].get_color(),
                        alpha=0.4,
                        zorder=3,
                    )
        ax.set_xticks(range(len(values)), [str(v[1] if v[0] == 0 else v[2]) for v in values])
        ax.set_xlabel(name)
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
        if len(lines) > 1:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle(f"{result['experiment']} sweep: {metric}, mean and 95% interval over seeds")
    fig.tight_layout()
    _save(fig, path)


def json_key(value: Any) -> Any:
    """A sortable stand-in for a setting's value (numbers as numbers, the rest as text)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (0, value, "")
    return (1, 0, str(value))


def plot_cost_curves(
    path: str | os.PathLike[str],
    curves: Mapping[str, tuple[NDArray[Any], NDArray[np.float64], NDArray[np.float64]]],
    title: str = "Learning curves",
) -> None:
    """Reward per episode against environment steps (left) and wall-clock seconds (right).

    curves: label -> (steps (E,) after each episode, seconds (K, E) since training
    began, rewards (K, E)), K seeds. Lines are means over seeds, bands min to max.
    """
    plt = _pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for label, (steps, seconds, rewards) in curves.items():
        r = np.atleast_2d(rewards)
        mean = r.mean(axis=0)
        (line,) = left.plot(steps, mean, label=f"{label} (mean of {r.shape[0]} seeds)")
        left.fill_between(steps, r.min(axis=0), r.max(axis=0), color=line.get_color(), alpha=0.2)
        right.plot(np.atleast_2d(seconds).mean(axis=0), mean, color=line.get_color(), label=label)
    left.set_xlabel("environment steps (learner decisions)")
    right.set_xlabel("wall-clock seconds of training (mean over seeds)")
    right.set_xscale("log")
    from matplotlib.ticker import NullFormatter

    right.xaxis.set_minor_formatter(NullFormatter())
    left.set_ylabel("total reward per episode")
    for ax in (left, right):
        ax.grid(alpha=0.3)
    legend_below(fig, left)
    fig.suptitle(title)
    _save(fig, path)


def plot_groups_over_time(
    path: str | os.PathLike[str],
    panels: Mapping[str, Mapping[str, NDArray[np.float64]]],
    marks: Mapping[str, float] | None = None,
) -> None:
    """Number of groups against the step, one panel per flock.

    panels: title -> label -> (K seeds, T) groups; lines are means, bands min to
    max. marks: label -> step of a vertical dotted line (the obstacle).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 3.8), squeeze=False)
    for ax, (title, curves) in zip(axes[0], panels.items(), strict=True):
        for k, (label, values) in enumerate(curves.items()):
            v = np.atleast_2d(values)
            t = np.arange(1, v.shape[1] + 1)
            colour = policy_colour(label, k)
            ax.plot(t, v.mean(axis=0), label=f"{label} (mean of {v.shape[0]} seeds)", color=colour)
            ax.fill_between(t, v.min(axis=0), v.max(axis=0), color=colour, alpha=0.12)
        for label, step in (marks or {}).items():
            ax.axvline(step, color="0.4", ls=":", lw=1.2)
            ax.text(step, ax.get_ylim()[1], f"{label} ", ha="right", va="top", fontsize="small")
        ax.set_xlabel("step")
        ax.set_ylabel("groups (birds within 60 of each other)")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    legend_outside(axes[0][-1])
    _save(fig, path)


def plot_against_strength(
    path: str | os.PathLike[str],
    panels: Mapping[tuple[str, str], Mapping[str, tuple[NDArray[Any], NDArray[Any], NDArray[Any]]]],
    units: Mapping[str, str] | None = None,
    trained_at: Mapping[str, float] | None = None,
) -> None:
    """A grid of panels (metric rows, noise columns): each flock's metric against the
    noise strength, mean with its 95% interval as a faint band.

    panels: (metric, noise) -> label -> (strengths (S,), mean (S,), [lo, hi] (S, 2)[,
    every seed's value (S, K), drawn as dots]);
    units: noise -> the unit of its strength (on the x axis); trained_at: noise -> the
    strength the noisy learners trained at (a dotted line).
    """
    plt = _pyplot()
    metrics = list(dict.fromkeys(m for m, _ in panels))
    noises = list(dict.fromkeys(k for _, k in panels))
    fig, axes = plt.subplots(
        len(metrics), len(noises), figsize=(3.6 * len(noises), 2.8 * len(metrics)), squeeze=False
    )
    for r, metric in enumerate(metrics):
        for c, noise in enumerate(noises):
            ax = axes[r][c]
            for k, (label, curve) in enumerate(panels[(metric, noise)].items()):
                x, mean, ci = curve[:3]
                colour = policy_colour(label, k)
                ax.plot(x, mean, marker="o", ms=3, lw=1.2, label=label, color=colour)
                ax.fill_between(x, ci[:, 0], ci[:, 1], color=colour, alpha=0.07)
                if len(curve) > 3:  # every seed's value, a little to the side of its mean
                    seeds = np.asarray(curve[3], dtype=np.float64)  # (S, K)
                    dx = 0.012 * (k - 2) * (np.max(x) - np.min(x) or 1.0)
                    xs = np.repeat(np.asarray(x, dtype=np.float64) + dx, seeds.shape[1])
                    ax.scatter(xs, seeds.ravel(), s=4, color=colour, alpha=0.5, lw=0)
            if trained_at and noise in trained_at:
                last = (r, c) == (0, len(noises) - 1)  # the panel that holds the legend
                ax.axvline(trained_at[noise], color="0.35", ls=":", lw=1.0,
                           label="trained at" if last else None)  # fmt: skip
            if r == 0:
                ax.set_title(noise)
            if r == len(metrics) - 1:
                unit = (units or {}).get(noise, "")
                ax.set_xlabel(f"strength ({unit})" if unit else "strength")
            if c == 0:
                ax.set_ylabel(metric)
            ax.grid(alpha=0.3)
    fig.tight_layout()
    legend_outside(axes[0][-1])
    _save(fig, path)
