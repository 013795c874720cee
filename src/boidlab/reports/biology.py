"""``boidlab reproduce biology``: the learned flock beside the classic models of collective
motion and what was measured on real flocks (the paper's Section 6.2, its last direction).

Four parts, every one over seeds (mean, 95% interval, every seed's value):

- **Vicsek et al. (1995)**: the order parameter against the noise amplitude for several
  N at one density, and against the density at one noise (their Figure 2);
- **Couzin et al. (2002)** in 2D: polarization and milling of the largest group as the
  orientation zone widens from a swarm and narrows back from a parallel group (their
  collective memory), with snapshots of a mill and a parallel group;
- **metric against topological** (Ballerini et al. 2008): formed Couzin and Reynolds
  flocks spread out at once, flown on with metric interactions and with the 7 nearest
  neighbours;
- **the table**: the learned flock, the Reynolds flock, Vicsek and Couzin (metric and
  topological) at 16, 64 and 256 birds on every metric of real flocks, beside the values
  published for starlings, and the velocity correlation length against flock size
  (Cavagna et al. 2010).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from boidlab.metrics import collective
from boidlab.metrics.flock import groups, polarization
from boidlab.metrics.stats import Summary, format_summary, summarize
from boidlab.policies.couzin import CouzinConfig, CouzinFlight
from boidlab.policies.vicsek import (
    MAX_NOISE,
    VicsekConfig,
    VicsekFlight,
    box_side,
    simulate_vicsek,
)
from boidlab.viz.collective import (
    plot_correlations,
    plot_couzin,
    plot_density_test,
    plot_group_snapshots,
    plot_vicsek,
)

TABLE_SIZES = (16, 64, 256)
TABLE_METRICS: dict[str, str] = {
    "polarization": "|mean unit heading| (1 = all parallel; higher is more ordered)",
    "milling": "angular momentum about the centroid (1 = a mill, 0 = none)",
    "nn_ratio": "mean nearest-neighbour distance / the model's interaction range",
    "anisotropy": "Ballerini's gamma, nearest neighbour (2D isotropic 0.5; 1 = beside)",
    "xi_ratio": "velocity correlation length / flock size (Cavagna's xi / L)",
    "groups": "groups linked within the interaction range (1 = one flock)",
}
"""The table's metrics, in order, with what each means."""

STARLINGS: dict[str, tuple[str, str]] = {
    "polarization": (
        "about 0.96",
        "Cavagna et al. 2010 (PNAS 107:11865), 3D tracks of flocks of 122 to 4268 "
        "starlings: flocks are highly ordered",
    ),
    "milling": (
        "not seen",
        "the flocks of Ballerini et al. 2008 and Cavagna et al. 2010 translate; none mills",
    ),
    "nn_ratio": (
        "about 0.5, derived",
        "Ballerini et al. 2008 (PNAS 105:1232) find that a bird heeds its 6 to 7 nearest "
        "neighbours; in a 3D flock of even density the 7th is 7^(1/3), about 1.9, times "
        "as far as the first, so the nearest sits at about half the interaction range",
    ),
    "anisotropy": (
        "well above isotropic",
        "Ballerini et al. 2008: nearest neighbours sit beside a bird more than ahead or "
        "behind (3D gamma well above the isotropic 1/3), fading by the 7th neighbour",
    ),
    "xi_ratio": (
        "about 0.35",
        "Cavagna et al. 2010: the correlation length grows with the flock, xi about 0.35 L "
        "(scale-free correlations)",
    ),
    "groups": ("1", "a flock in the field studies is one group"),
}
"""What field studies of starlings report, each with its source. They are 3D flocks of
thousands, filmed for seconds; a 2D model of 16 to 256 birds may differ for that alone
(a 2D isotropic gamma is 1/2, not 1/3)."""


@dataclass(frozen=True)
class BiologySettings:
    """Sizes and lengths of the experiment: small by default, the published ones with
    ``full``."""

    vicsek_sizes: tuple[int, ...] = (40, 100, 400)
    vicsek_noise_points: int = 13
    vicsek_density: float = 4.0
    vicsek_steps: int = 1000
    vicsek_density_box: float = 10.0
    vicsek_densities: tuple[float, ...] = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
    vicsek_density_noise: float = 2.0
    couzin_size: int = 100
    couzin_widths: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0)
    couzin_stage_steps: int = 1000
    spreads: tuple[float, ...] = (1.0, 4.0, 16.0, 32.0, 64.0)
    density_steps: int = 2000
    table_steps: int = 1000
    topological_k: int = 7
    reynolds_size: int = 64

    @classmethod
    def full(cls) -> BiologySettings:
        """Vicsek's sizes up to 4000 birds and his box of side 20, longer runs."""
        return cls(
            vicsek_sizes=(40, 100, 400, 4000),
            vicsek_noise_points=21,
            vicsek_steps=4000,
            vicsek_density_box=20.0,
            couzin_stage_steps=3000,
            density_steps=5000,
            table_steps=3000,
        )


COUZIN = CouzinConfig(turning_rate=100.0)
"""The Couzin model flown here: the paper's Table 1 but a turning rate of 100 degrees a
second, not 40. In 2D at 40 the group mills at every orientation width up to 12 (the
report measures it again, ``couzin.paper_turning_rate``), so no parallel state appears;
at 100 a mill, a parallel group and the hysteresis loop between them do."""
COUZIN_START_SPACING = 2.0
"""Mean starting spacing of a Couzin group, repulsion radii (denser starts scatter)."""
VICSEK_TABLE_NOISE = 1.0
"""Vicsek's noise in the table: well inside the ordered phase at density 4."""
PARALLEL_WIDTH = 12.0
"""Couzin's orientation width in the table: the widest of the sweep (a parallel group)."""


def _summaries(values: NDArray[np.float64]) -> list[Summary]:
    """One summary per row of values (points, seeds)."""
    return [summarize(row) for row in np.asarray(values)]


def _start_radius(n: int, spacing: float) -> float:
    """The disc that gives n birds a mean spacing (square root of area per bird)."""
    return spacing * math.sqrt(n / math.pi)


# ---------------------------------------------------------------- Vicsek


def run_vicsek(settings: BiologySettings, seeds: list[int]) -> dict[str, Any]:
    """Order against noise for each N (at the density) and against density (at one
    noise), averaged over each run's second half."""
    cfg = VicsekConfig()
    noise = np.linspace(0.0, MAX_NOISE, settings.vicsek_noise_points)
    steps, last = settings.vicsek_steps, settings.vicsek_steps // 2
    by_size = {}
    for n in settings.vicsek_sizes:
        box = box_side(n, settings.vicsek_density)
        order = simulate_vicsek(cfg, n, box, noise, seeds, steps, last)
        by_size[str(n)] = {"order": _summaries(order), "box": box}
    by_density = []
    side = settings.vicsek_density_box
    for rho in settings.vicsek_densities:
        n = max(2, round(rho * side * side))
        eta = np.array([settings.vicsek_density_noise])
        by_density.append(summarize(simulate_vicsek(cfg, n, side, eta, seeds, steps, last)[0]))
    steepest = {
        n: float(np.max(-np.diff([s["mean"] for s in v["order"]]) / np.diff(noise)))
        for n, v in by_size.items()
    }
    return {
        "noise": noise.tolist(),
        "density": settings.vicsek_density,
        "steps": steps,
        "by_size": by_size,
        "steepest_drop": steepest,
        "by_density": {
            "density": list(settings.vicsek_densities),
            "box": side,
            "noise": settings.vicsek_density_noise,
            "order": by_density,
        },
    }


# ---------------------------------------------------------------- Couzin


def _group_order(flight: CouzinFlight, radius: float) -> tuple[list[float], list[float], list[int]]:
    """Polarization and milling of each world's largest group, and its group count."""
    pol, mill, count = [], [], []
    for pos, head in zip(flight.positions, flight.headings, strict=True):
        members = collective.largest_group(pos, radius)
        pol.append(polarization(head[members]))
        mill.append(collective.milling(pos[members], head[members]))
        count.append(groups(pos, radius))
    return pol, mill, count


def _sweep(
    flight: CouzinFlight, cfg: CouzinConfig, widths: list[float], steps: int
) -> tuple[dict[str, list[Summary]], list[tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    """Fly each width in turn from where the last left the birds; the largest group's
    polarization and milling averaged over each stage's second half (every 10th step),
    and seed 0's birds at each stage's end."""
    out: dict[str, list[Summary]] = {"polarization": [], "milling": [], "groups": []}
    ends = []
    for width in widths:
        stage = cfg.with_orientation_width(width)
        pol, mill, count = [], [], []
        for t in range(steps):
            flight.step(stage)
            if t >= steps // 2 and (steps - 1 - t) % 10 == 0:
                p, m, g = _group_order(flight, stage.attraction)
                pol.append(p)
                mill.append(m)
                count.append(g)
        out["polarization"].append(summarize(np.mean(pol, axis=0)))
        out["milling"].append(summarize(np.mean(mill, axis=0)))
        out["groups"].append(summarize(np.mean(count, axis=0)))
        ends.append((flight.positions[0].copy(), flight.headings[0].copy()))
    return out, ends


def run_couzin(settings: BiologySettings, seeds: list[int], out: Path) -> dict[str, Any]:
    """The hysteresis sweep: up from a swarm, then back down from where it ended; and the
    same sweep up at the paper's turning rate."""
    n, widths = settings.couzin_size, list(settings.couzin_widths)
    radius = _start_radius(n, COUZIN_START_SPACING)
    flight = CouzinFlight(seeds, n, radius)
    up, up_ends = _sweep(flight, COUZIN, widths, settings.couzin_stage_steps)
    down, down_ends = _sweep(flight, COUZIN, widths[::-1], settings.couzin_stage_steps)
    down = {k: v[::-1] for k, v in down.items()}
    down_ends = down_ends[::-1]
    paper = CouzinConfig()
    paper_up, _ = _sweep(CouzinFlight(seeds, n, radius), paper, widths, settings.couzin_stage_steps)
    mill_at = int(np.argmax([s["mean"] for s in up["milling"]]))
    snapshots = [
        (f"mill: delta r_o = {widths[mill_at]:g}, width increasing", *up_ends[mill_at]),
        (f"parallel: delta r_o = {widths[-1]:g}", *up_ends[-1]),
        (f"delta r_o = {widths[mill_at]:g}, width decreasing", *down_ends[mill_at]),
    ]
    plot_group_snapshots(out / "couzin_snapshots.png", snapshots)
    plot_couzin(out / "couzin.png", widths, up, down)
    return {
        "orientation_zone": widths,
        "size": n,
        "stage_steps": settings.couzin_stage_steps,
        "config": {
            "repulsion": COUZIN.repulsion,
            "attraction_width": COUZIN.attraction - COUZIN.orientation,
            "field_of_view": COUZIN.field_of_view,
            "turning_rate": COUZIN.turning_rate,
            "speed": COUZIN.speed,
            "noise": COUZIN.noise,
            "tau": COUZIN.tau,
        },
        "increasing": up,
        "decreasing": down,
        "paper_turning_rate": {"turning_rate": paper.turning_rate, "increasing": paper_up},
    }


# ---------------------------------------------------------------- metric / topological


class MigratingFlock:
    """boidlab's leader-less migrating Reynolds flock (:mod:`boidlab.tasks.leaderless`)
    in one world per seed, as the spread test flies it: every bird seeks the same far
    goal (no bird knows where the others are but through its neighbours), so the
    flock holds together through its neighbours alone. ``positions`` and ``headings``
    are the birds' (the goal, bird 0, left out), as :class:`CouzinFlight`'s."""

    def __init__(self, seeds: list[int], size: int) -> None:
        from boidlab.core.batch import FlockBatch
        from boidlab.policies.flock_rules import FlockRulesPolicy
        from boidlab.sim.seeding import Purpose, episode_stream
        from boidlab.tasks.leaderless import LeaderlessConfig, leaderless_setup

        self.config = LeaderlessConfig()
        rules = FlockRulesPolicy(self.config.rules)
        states = [
            leaderless_setup(self.config, rules, size + 1, episode_stream(s, Purpose.EVAL, 0)).state
            for s in seeds
        ]
        self.batch = FlockBatch(
            np.stack([s.positions for s in states]),
            np.stack([s.headings for s in states]),
            np.stack([s.speeds for s in states]),
            leader=0,
        )

    @property
    def positions(self) -> NDArray[np.float64]:
        """(B, N, 2) the birds' places."""
        return self.batch.positions[:, 1:]

    @positions.setter
    def positions(self, value: NDArray[np.float64]) -> None:
        self.batch.positions[:, 1:] = value

    @property
    def headings(self) -> NDArray[np.float64]:
        """(B, N) the birds' headings, degrees."""
        return self.batch.headings[:, 1:]

    def step(self, cfg: Any) -> None:
        """One step of every world, the birds following the rules ``cfg``
        (:class:`FlockRulesConfig`), the goal standing still."""
        from boidlab.policies.flock_rules import FlockRulesPolicy

        self.batch = FlockRulesPolicy(cfg).step_batch(self.batch, self.config.world)


def _spread_test(
    formed: Any, models: dict[str, Any], factors: list[float], steps: int, reach: float
) -> dict[str, Any]:
    """Spread the formed flock of every world about its centre by each factor, fly it
    ``steps`` steps under each model, and measure the largest group (its share of the
    birds and its polarization) and the number of groups, linked within ``reach``."""
    import copy

    n = formed.positions.shape[1]
    before = np.mean([collective.nearest_neighbour_distances(p).mean() for p in formed.positions])
    shares: dict[str, list[Summary]] = {}
    order: dict[str, list[Summary]] = {}
    parts: dict[str, list[Summary]] = {}
    for label, cfg in models.items():
        shares[label], order[label], parts[label] = [], [], []
        for f in factors:
            flight = copy.deepcopy(formed)
            centre = flight.positions.mean(axis=1, keepdims=True)
            flight.positions = centre + f * (flight.positions - centre)
            for _ in range(steps):
                flight.step(cfg)
            share, pol = [], []
            for p, h in zip(flight.positions, flight.headings, strict=True):
                members = collective.largest_group(p, reach)
                share.append(members.size / n)
                pol.append(polarization(h[members]))
            shares[label].append(summarize(share))
            order[label].append(summarize(pol))
            parts[label].append(summarize([groups(p, reach) for p in flight.positions]))
    return {
        "expansion": factors,
        "spacing": [float(before * f) for f in factors],
        "steps": steps,
        "size": n,
        "reach": reach,
        "largest_group_share": shares,
        "largest_group_polarization": order,
        "groups": parts,
    }


def run_density_test(settings: BiologySettings, seeds: list[int]) -> dict[str, Any]:
    """Ballerini's argument as an experiment: a flock, formed with metric interactions,
    is spread out about its centre by each factor of ``settings.spreads`` (a sudden
    density change, as a predator's attack makes), then flies on with metric
    interactions or with its k nearest neighbours; the share of birds in the largest
    group (and its polarization) at the end. Twice: a parallel Couzin group (its
    zones), and boidlab's leader-less migrating Reynolds flock (its neighbour radius;
    ``reynolds``)."""
    k = settings.topological_k
    metric = COUZIN.with_orientation_width(PARALLEL_WIDTH)
    formed = CouzinFlight(
        seeds,
        settings.couzin_size,
        _start_radius(settings.couzin_size, COUZIN_START_SPACING),
        stream=100,
    )
    for _ in range(settings.density_steps):
        formed.step(metric)
    couzin = _spread_test(
        formed,
        {"metric zones": metric, f"topological, k = {k}": replace(metric, topological=k)},
        list(settings.spreads),
        settings.density_steps,
        metric.attraction,
    )
    flock = MigratingFlock(seeds, settings.reynolds_size)
    rules = flock.config.rules
    for _ in range(settings.density_steps):
        flock.step(rules)
    couzin["reynolds"] = _spread_test(
        flock,
        {"metric radius": rules, f"topological, k = {k}": replace(rules, topological=k)},
        list(settings.spreads),
        settings.density_steps,
        flock.config.world.neighbour_radius,
    )
    return couzin


# ---------------------------------------------------------------- the table


def _metrics_of(
    snapshots: list[tuple[NDArray[np.float64], NDArray[np.float64]]], reach: float | None
) -> dict[str, float]:
    """The table's metrics of one run: each a mean over its snapshots."""
    rows = []
    for pos, head in snapshots:
        nn = collective.nearest_neighbour_distances(pos).mean()
        size = collective.flock_diameter(pos)
        r, c = collective.velocity_correlation(pos, head, np.ones(head.shape[0]), size, 20)
        xi = collective.correlation_length(r, c)
        rows.append(
            {
                "polarization": polarization(head),
                "milling": collective.milling(pos, head),
                "nn_ratio": nn / reach if reach else math.nan,
                "anisotropy": collective.anisotropy(pos, head),
                "xi_ratio": xi / size if size > 0 else math.nan,
                "groups": float(groups(pos, reach)) if reach else math.nan,
                "_xi": xi,
                "_size": size,
            }
        )
    return {k: float(np.nanmean([r[k] for r in rows])) for k in rows[0]}


def _flock_task_runs(
    size: int, seeds: list[int], steps: int, learned: bool, topological: int = 0
) -> list[list[tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    """boidlab's flock task (leader and all) flown by the shipped learned weights or the
    Reynolds rules (metric, or with each bird's ``topological`` nearest); each seed's
    snapshots over the second half of its run."""
    from boidlab.policies import LinearQPolicy
    from boidlab.policies.flock_rules import FlockRulesPolicy
    from boidlab.reference import reference_weights
    from boidlab.tasks.flock import FlockConfig, evaluate_seeds

    config = FlockConfig()
    if learned:
        w = reference_weights("flock")
        policies = [LinearQPolicy(w.feature_set, w.weights) for _ in seeds]
    else:
        rules = FlockRulesPolicy(replace(config.rules, topological=topological))
        policies = [rules for _ in seeds]
    at = list(range(steps // 2, steps, 10))
    _, recorded = evaluate_seeds(config, policies, size, seeds, steps, record_at=at)
    return [[(recorded[t][0][k], recorded[t][1][k]) for t in at] for k in range(len(seeds))]


def _vicsek_runs(
    size: int, seeds: list[int], steps: int
) -> list[list[tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    """Vicsek's model in its ordered phase (density 4); positions unwrapped for the
    metrics (they are taken as the birds' minimum images about the flock's first bird)."""
    from boidlab.core.periodic import minimum_image

    cfg = VicsekConfig(noise=VICSEK_TABLE_NOISE)
    box = box_side(size, 4.0)
    flight = VicsekFlight(cfg, size, box, [cfg.noise] * len(seeds), seeds, [99] * len(seeds))
    runs: list[list[Any]] = [[] for _ in seeds]
    for t in range(steps):
        flight.step()
        if t >= steps // 2 and (steps - 1 - t) % 10 == 0:
            for k, pos in enumerate(flight.positions):
                local = pos[0] + minimum_image(pos - pos[0], box)
                runs[k].append((local, flight.headings[k].copy()))
    return runs


def _couzin_runs(
    size: int, seeds: list[int], steps: int, k: int = 0
) -> list[list[tuple[NDArray[np.float64], NDArray[np.float64]]]]:
    """Couzin's model at the parallel width (metric, or topological with ``k``)."""
    cfg = replace(COUZIN.with_orientation_width(PARALLEL_WIDTH), topological=k)
    flight = CouzinFlight(seeds, size, _start_radius(size, COUZIN_START_SPACING), stream=7)
    runs: list[list[Any]] = [[] for _ in seeds]
    for t in range(2 * steps):
        flight.step(cfg)
        if t >= steps and (2 * steps - 1 - t) % 10 == 0:
            for w in range(len(seeds)):
                runs[w].append((flight.positions[w].copy(), flight.headings[w].copy()))
    return runs


def run_table(settings: BiologySettings, seeds: list[int], out: Path) -> dict[str, Any]:
    """Every model at every size of :data:`TABLE_SIZES` on :data:`TABLE_METRICS`."""
    from boidlab.tasks.flock import FlockConfig

    reach_flock = FlockConfig().world.neighbour_radius
    k = settings.topological_k
    steps = settings.table_steps
    models: dict[str, tuple[Callable[[int], list[Any]], float | None]] = {
        "learned flock (flock-v1)": (
            lambda n: _flock_task_runs(n, seeds, steps, learned=True),
            reach_flock,
        ),
        "Reynolds flock": (lambda n: _flock_task_runs(n, seeds, steps, learned=False), reach_flock),
        f"Reynolds flock, topological k = {k}": (
            lambda n: _flock_task_runs(n, seeds, steps, learned=False, topological=k),
            reach_flock,
        ),
        "Vicsek": (lambda n: _vicsek_runs(n, seeds, steps), VicsekConfig().radius),
        "Couzin": (
            lambda n: _couzin_runs(n, seeds, steps),
            COUZIN.with_orientation_width(PARALLEL_WIDTH).attraction,
        ),
        f"Couzin, topological k = {k}": (
            lambda n: _couzin_runs(n, seeds, steps, k),
            COUZIN.with_orientation_width(PARALLEL_WIDTH).attraction,
        ),
    }
    table: dict[str, dict[int, dict[str, Summary]]] = {}
    lengths: dict[str, tuple[list[float], list[float]]] = {}
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, (fly, reach) in models.items():
        table[name] = {}
        sizes_seen, xis = [], []
        for n in TABLE_SIZES:
            runs = fly(n)
            per_seed = [_metrics_of(run, reach) for run in runs]
            table[name][n] = {m: summarize([r[m] for r in per_seed]) for m in TABLE_METRICS}
            sizes_seen.append(float(np.mean([r["_size"] for r in per_seed])))
            xis.append(float(np.nanmean([r["_xi"] for r in per_seed])))
            if n == TABLE_SIZES[-1]:
                pos, head = runs[0][-1]
                size = collective.flock_diameter(pos)
                r, c = collective.velocity_correlation(pos, head, np.ones(head.shape[0]), size, 20)
                curves[name] = (r / size, c)
        lengths[name] = (sizes_seen, xis)
    plot_correlations(out / "correlation.png", curves, lengths)
    return {
        "sizes": list(TABLE_SIZES),
        "metrics": TABLE_METRICS,
        "models": {name: {str(n): v for n, v in rows.items()} for name, rows in table.items()},
        "correlation_length": {
            name: {"flock_size": s, "xi": x} for name, (s, x) in lengths.items()
        },
        "starlings": {m: {"value": v, "source": src} for m, (v, src) in STARLINGS.items()},
    }


# ---------------------------------------------------------------- one model, by hand


def fly_model(
    name: str,
    n: int,
    steps: int,
    seed: int,
    settings: list[str],
    density: float = 4.0,
    k: int | None = None,
) -> dict[str, float]:
    """``boidlab model``: fly one world of Vicsek's or Couzin's model (``settings``:
    FIELD=VALUE for its configuration) from its random start; the metrics at the end."""
    from boidlab.core.errors import BoidlabError
    from boidlab.core.neighbours import check_topological
    from boidlab.core.overrides import apply_overrides

    if name == "vicsek":
        cfg = apply_overrides(VicsekConfig(), settings, "--set")
        box = box_side(n, density)
        order = simulate_vicsek(cfg, n, box, np.array([cfg.noise]), [seed], steps, 1)
        return {"order parameter": float(order[0, 0]), "box side": box}
    if name != "couzin":
        raise BoidlabError(f"unknown model {name!r}; valid models are couzin, vicsek")
    couzin = apply_overrides(COUZIN, settings, "--set")
    if k is not None:
        check_topological(k, n)
        couzin = replace(couzin, topological=k)
    flight = CouzinFlight([seed], n, _start_radius(n, COUZIN_START_SPACING))
    for _ in range(steps):
        flight.step(couzin)
    pos, head = flight.positions[0], flight.headings[0]
    members = collective.largest_group(pos, couzin.attraction)
    return {
        "polarization": polarization(head),
        "milling": collective.milling(pos, head),
        "largest group": members.size / n,
        "groups": float(groups(pos, couzin.attraction)),
        "nearest neighbour": float(collective.nearest_neighbour_distances(pos).mean()),
    }


# ---------------------------------------------------------------- the experiment


def reproduce_biology(
    out: Path,
    seeds: list[int],
    *,
    full: bool = False,
    workers: int = 1,
    progress: bool = True,
    settings: BiologySettings | None = None,
) -> tuple[dict[str, Any], str]:
    """Run the four parts over ``seeds`` into ``out``; return the results and the report
    section. ``settings``: the sizes and lengths (the defaults, or their ``full()`` with
    ``full``). ``workers`` is accepted for reproduce's sake: each part flies its seeds
    as one batch."""
    if settings is None:
        settings = BiologySettings.full() if full else BiologySettings()
    out.mkdir(parents=True, exist_ok=True)
    parts = ["vicsek", "couzin", "topological", "table"]
    results: dict[str, Any] = {"experiment": "biology", "seeds": list(seeds), "full": full}
    bar = tqdm(parts, desc="biology", disable=not progress, leave=False)
    for part in bar:
        bar.set_postfix_str(part)
        if part == "vicsek":
            results["vicsek"] = run_vicsek(settings, seeds)
            v = results["vicsek"]
            plot_vicsek(
                out / "vicsek.png",
                v["noise"],
                {n: s["order"] for n, s in v["by_size"].items()},
                v["by_density"]["density"],
                v["by_density"]["order"],
                v["by_density"]["noise"],
                v["density"],
            )
        elif part == "couzin":
            results["couzin"] = run_couzin(settings, seeds, out)
        elif part == "topological":
            results["topological"] = run_density_test(settings, seeds)
            t = results["topological"]
            plot_density_test(
                out / "topological.png",
                {"Couzin (repulsion radii)": t, "Reynolds (world units)": t["reynolds"]},
            )
        else:
            results["table"] = run_table(settings, seeds, out)
    return results, biology_report(results, out.name)


def _spread_table(test: dict[str, Any]) -> list[str]:
    """One spread test as a table: a row per factor."""
    rows = [
        "| spread | nearest-neighbour spacing | "
        + " | ".join(f"largest group: {m}" for m in test["largest_group_share"])
        + " | "
        + " | ".join(f"groups: {m}" for m in test["groups"])
        + " |",
        "|---|---|" + "---|" * (2 * len(test["groups"])),
    ]
    for i, sp in enumerate(test["spacing"]):
        cells = [_fmt(curve[i]) for curve in test["largest_group_share"].values()]
        cells += [_fmt(curve[i]) for curve in test["groups"].values()]
        rows.append(f"| x{test['expansion'][i]:g} | {sp:.3g} | " + " | ".join(cells) + " |")
    return rows


def _fmt(s: Summary) -> str:
    return "n/a" if math.isnan(s["mean"]) else format_summary(s, ".2f")


def biology_report(results: dict[str, Any], folder: str) -> str:
    """The biology section of report.md."""
    v, c, t, tab = results["vicsek"], results["couzin"], results["topological"], results["table"]
    seeds = len(results["seeds"])
    noise = v["noise"]
    lines = [
        "## Flocks of nature and the classic models (the paper's Section 6.2)",
        "",
        f"{seeds} seeds a point; mean [95% interval] (the interval only with 3 seeds or "
        "more). Lengths are each model's own: Vicsek's in interaction radii, Couzin's in "
        "repulsion radii, boidlab's flock in world units.",
        "",
        "### Vicsek et al. (1995): the order parameter against noise",
        "",
        f"Constant speed 0.03, radius 1, density {v['density']:g} in a periodic box, "
        f"random starts, the order parameter averaged over the second half of "
        f"{v['steps']} steps.",
        "",
        "| N | " + " | ".join(f"eta {x:.2f}" for x in noise[:: max(1, len(noise) // 6)]) + " |",
        "|---|" + "---|" * len(noise[:: max(1, len(noise) // 6)]),
    ]
    for n, s in v["by_size"].items():
        picked = s["order"][:: max(1, len(noise) // 6)]
        lines.append(f"| {n} | " + " | ".join(_fmt(x) for x in picked) + " |")
    drops = ", ".join(f"{float(d):.2f} at N = {n}" for n, d in v["steepest_drop"].items())
    lines += [
        "",
        f"The steepest fall of the order parameter per radian of noise: {drops}. "
        f"Against density at eta = {v['by_density']['noise']:g} (box of side "
        f"{v['by_density']['box']:g}): "
        + ", ".join(
            f"{d:g}: {s['mean']:.2f}"
            for d, s in zip(v["by_density"]["density"], v["by_density"]["order"], strict=True)
        )
        + ".",
        "",
        f"![Vicsek's order parameter]({folder}/vicsek.png)",
        "",
        "### Couzin et al. (2002) in 2D: collective memory",
        "",
        f"{c['size']} birds; repulsion radius 1, attraction zone "
        f"{c['config']['attraction_width']:g} wide, field of view "
        f"{c['config']['field_of_view']:g} degrees, speed "
        f"{c['config']['speed']:g} a second, noise {c['config']['noise']:g} rad, tau "
        f"{c['config']['tau']:g} s, turning rate {c['config']['turning_rate']:g} degrees a "
        f"second (the paper's is 40: see below). Each width flies {c['stage_steps']} steps "
        "from where the last left the birds, up from a swarm and back down; polarization "
        "and milling of the largest group over each stage's second half.",
        "",
        "| delta r_o | P up | P down | m up | m down | groups up | groups down |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, w in enumerate(c["orientation_zone"]):
        cells = [
            _fmt(c[d][m][i])
            for m in ("polarization", "milling", "groups")
            for d in ("increasing", "decreasing")
        ]
        lines.append(f"| {w:g} | " + " | ".join(cells) + " |")
    paper = c["paper_turning_rate"]["increasing"]
    lines += [
        "",
        f"At the paper's turning rate ({c['paper_turning_rate']['turning_rate']:g} degrees a "
        "second) the same sweep up gives milling "
        + ", ".join(f"{s['mean']:.2f}" for s in paper["milling"])
        + " and polarization "
        + ", ".join(f"{s['mean']:.2f}" for s in paper["polarization"])
        + ": in 2D at that rate the group mills at every width, so the experiment flies the "
        "faster turn, with which a mill and a parallel group appear.",
        "",
        f"![Couzin's hysteresis]({folder}/couzin.png)",
        "",
        f"![a mill and a parallel group]({folder}/couzin_snapshots.png)",
        "",
        "### Metric against topological interaction (Ballerini et al. 2008)",
        "",
        f"A flock formed with metric interactions over {t['steps']} steps is spread out "
        "about its centre at once by each factor (a sudden density change, as an attack "
        f"makes), then flies {t['steps']} steps more with metric interactions or with "
        "each bird's k nearest neighbours; the share of birds in the largest group at "
        "the end, and the number of groups (birds linked within the metric reach). "
        f"First a parallel group of {t['size']} Couzin birds (delta r_o = "
        f"{PARALLEL_WIDTH:g}, reach: the attraction radius {t['reach']:g}); then "
        f"boidlab's leader-less migrating Reynolds flock of {t['reynolds']['size']} "
        "(every bird seeks the same far goal; reach: the neighbour radius "
        f"{t['reynolds']['reach']:g} world units).",
        "",
        *_spread_table(t),
        "",
        *_spread_table(t["reynolds"]),
        "",
        f"![metric against topological]({folder}/topological.png)",
        "",
        "### Side by side, and beside real starlings",
        "",
        "Each model in its own state: boidlab's flock behind its leader (the shipped "
        f"flock-v1 weights, and the Reynolds rules), Vicsek at eta = {VICSEK_TABLE_NOISE:g} "
        f"and density 4, Couzin at delta r_o = {PARALLEL_WIDTH:g} (a parallel group); "
        "metrics averaged over the second half of each run. The interaction range is "
        "the Reynolds neighbour radius (60) for boidlab's flocks, r for Vicsek, the "
        "attraction radius for Couzin. Velocity correlations use the headings (unit "
        "speed); Vicsek's box is periodic, so its positions are taken about one bird.",
        "",
    ]
    for metric, meaning in tab["metrics"].items():
        value, source = tab["starlings"][metric]["value"], tab["starlings"][metric]["source"]
        lines += [
            f"**{metric}** (target: near the starlings' value): {meaning}. Starlings: "
            f"{value} ({source}).",
            "",
            "| model | " + " | ".join(f"{n} birds" for n in tab["sizes"]) + " |",
            "|---|" + "---|" * len(tab["sizes"]),
        ]
        for name, rows in tab["models"].items():
            lines.append(
                f"| {name} | " + " | ".join(_fmt(rows[str(n)][metric]) for n in tab["sizes"]) + " |"
            )
        lines.append("")
    lines += [
        "The starlings' values are from 3D flocks of hundreds to thousands filmed for "
        "seconds; a 2D model of 16 to 256 birds may differ for that alone (an isotropic "
        "gamma is 1/2 in 2D, 1/3 in 3D), and boidlab's flock follows a leader, which no "
        "starling does.",
        "",
        f"![velocity correlations]({folder}/correlation.png)",
        "",
    ]
    return "\n".join(lines)
