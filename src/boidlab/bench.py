"""``boidlab bench`` / ``python -m boidlab.bench``: how fast a step is, printed and saved.

Times the Reynolds flock step (agent-steps per second) and the Q-learning
step (agent-decisions per second: flock-v1 features of all 91 actions for
every bird, epsilon-greedy choice, TD update) for flocks of several sizes at
a uniform density (about 10 neighbours within 30 units) and clustered (after
200 steps of Reynolds flocking), with the NumPy reference (k-d tree, feature
arrays) and the fast path (compiled cell grid and kernels) in the same run, so
that their ratio is fair on a noisy machine; each figure is the best of three
runs (:data:`REPEATS`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np

from boidlab import __version__
from boidlab.core import backend, neighbours
from boidlab.core.world import FlockState, Role, WorldConfig, make_state
from boidlab.features import get_feature_set
from boidlab.features.base import Snapshot
from boidlab.policies import LinearQPolicy
from boidlab.policies.flock_rules import FlockRulesPolicy

WORLD = WorldConfig()
DENSITY_AREA = np.pi * 30.0**2 / 10  # world units^2 per bird: ~10 neighbours within 30


def uniform_flock(n: int, rng: np.random.Generator) -> FlockState:
    """``n`` birds (bird 0 the leader) spread uniformly at the benchmark density."""
    side = np.sqrt(n * DENSITY_AREA)
    return make_state(
        rng.uniform(0, side, (n, 2)),
        rng.uniform(0, 360, n),
        np.full(n, 2.0),
        [Role.LEADER] + [Role.RULES] * (n - 1),
    )


REPEATS = 3
"""Each measurement is the best of this many runs of a third of its time (as timeit
advises: on a shared machine the others' load only ever slows a run down)."""


def _run_for(step: Callable[[], None], seconds: float, min_steps: int = 2) -> tuple[int, float]:
    """(steps, seconds) of running ``step`` for at least ``seconds`` and ``min_steps``."""
    count, start = 0, time.perf_counter()
    while True:
        step()
        count += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and count >= min_steps:
            return count, elapsed


def _timed(step: Callable[[], None], seconds: float) -> tuple[int, float]:
    """(steps, seconds) of the fastest of :data:`REPEATS` runs of ``step``, each of at
    least ``seconds / REPEATS`` and 2 steps."""
    step()  # warm up (and compile)
    best = (0, np.inf)
    for _ in range(REPEATS):
        count, elapsed = _run_for(step, seconds / REPEATS)
        if count / elapsed > best[0] / best[1]:
            best = (count, elapsed)
    return best


def _rules_step(state: FlockState) -> Callable[[], None]:
    """One Reynolds flock step a call (decide and move every bird; the leader flies
    straight on), from ``state`` on."""
    policy = FlockRulesPolicy()
    box = {"s": state}

    def step() -> None:
        box["s"] = policy.step(box["s"], WORLD)

    return step


def _q_step(state: FlockState) -> Callable[[], None]:
    """One learning step a call (features, choice, TD update) of every bird but the
    leader in ``state``. The weights start again each call: the same transition learnt
    over and over would drive them to overflow, and the timing would be of infinities."""
    start = np.array([-38.0, -28.0, -5.0, 1.0])
    policy = LinearQPolicy(get_feature_set("flock-v1"), start, epsilon=0.2, learning=True)
    birds = np.arange(1, state.n)
    rng = np.random.default_rng(0)
    snap = Snapshot.of(state, WORLD)
    rewards = np.zeros(birds.size)

    def step() -> None:
        policy.weights_ = start.copy()
        policy.act(snap, birds, rng)
        policy.observe(rewards)

    return step


@contextmanager
def _method(method: str) -> Iterator[None]:
    """The reference (NumPy, the k-d tree) or the fast path (cell grid, kernels)."""
    if method == "reference":
        with backend.use_reference():
            yield
        return
    previous = neighbours.DEFAULT_METHOD
    neighbours.DEFAULT_METHOD = "auto"
    try:
        yield
    finally:
        neighbours.DEFAULT_METHOD = previous


def clustered(state: FlockState, steps: int = 200) -> FlockState:
    """The flock after ``steps`` steps of Reynolds flocking (its clumps are the hard case)."""
    policy = FlockRulesPolicy()
    for _ in range(steps):
        state = policy.step(state, WORLD)
    return state


def run(
    sizes: Sequence[int], seconds: float, methods: Sequence[str], cluster_limit: int
) -> list[dict]:
    """One row per size, layout and method: {n, layout, method, rules_rate, q_rate}.

    Every measurement is taken in :data:`REPEATS` rounds over all of them (each
    round a third of its time) and is the best of its rounds: a burst of the
    machine's other load slows one round of many measurements, not one measurement.
    """
    rng = np.random.default_rng(0)
    cases = []  # (its row, its figure, agents a step, one step a call)
    rows: list[dict] = []
    for n in sizes:
        layouts = {"uniform": uniform_flock(n, rng)}
        if n <= cluster_limit:
            layouts["clustered"] = clustered(layouts["uniform"])
        for layout, state in layouts.items():
            for method in methods:
                row = {"n": n, "layout": layout, "method": method}
                rows.append(row)
                cases.append((row, "rules_rate", n, _rules_step(state)))
                cases.append((row, "q_rate", n - 1, _q_step(state)))
    for row, _, _, step in cases:
        with _method(row["method"]):
            step()  # warm up (and compile)
    for _ in range(REPEATS):
        for row, figure, agents, step in cases:
            with _method(row["method"]):
                count, elapsed = _run_for(step, seconds / REPEATS, min_steps=1)
            row[figure] = max(row.get(figure, 0.0), agents * count / elapsed)
    return rows


def batch_rules_rate(worlds: int, size: int, seconds: float, method: str) -> float:
    """Agent-steps per second of the Reynolds step of ``worlds`` worlds of ``size`` birds,
    stepped as one batch (fast) or world by world with the NumPy reference."""
    from boidlab.core.batch import FlockBatch

    rng = np.random.default_rng(1)
    batch = FlockBatch.stack([uniform_flock(size, rng) for _ in range(worlds)])
    policy = FlockRulesPolicy()
    box = {"b": batch}

    def step() -> None:
        box["b"] = policy.step_batch(box["b"], WORLD)

    with _method(method):
        count, elapsed = _timed(step, seconds)
    return worlds * size * count / elapsed


def mesa_rate(n: int, seconds: float) -> tuple[float, str]:
    """Agent-steps per second of Mesa's boid flockers example (``mesa.examples``) with
    ``n`` birds at the benchmark density, seeing as far as ours (the neighbour radius)
    and keeping the crash radius apart; and Mesa's version."""
    try:
        import mesa
        from mesa.examples.basic.boid_flockers.model import BoidFlockers
    except ImportError:
        from boidlab.core.errors import BoidlabError

        raise BoidlabError("--peers needs Mesa: pip install 'boidlab[bench]'") from None
    side = float(np.sqrt(n * DENSITY_AREA))
    model = BoidFlockers(
        population_size=n,
        width=side,
        height=side,
        speed=2,
        vision=WORLD.neighbour_radius,
        separation=WORLD.crash_radius,
        seed=0,
    )
    count, elapsed = _timed(model.step, seconds)
    return n * count / elapsed, str(mesa.__version__)


def _fast(rows: list[dict], n: int, layout: str) -> dict | None:
    for r in rows:
        if r["n"] == n and r["layout"] == layout and r["method"] == "fast":
            return r
    return None


def flat_cost(rows: list[dict], small: int = 4096) -> dict | None:
    """How much more a fast agent-step costs in the largest uniform flock than at
    ``small`` birds (1: the step is O(N)); None without both sizes."""
    large = max(r["n"] for r in rows)
    a, b = _fast(rows, small, "uniform"), _fast(rows, large, "uniform")
    if a is None or b is None or large <= small:
        return None
    return {
        "small": small,
        "large": large,
        "rules": a["rules_rate"] / b["rules_rate"],
        "q": a["q_rate"] / b["q_rate"],
    }


def check_targets(
    rows: list[dict], batch: list[dict], peers: list[dict], world_size: int
) -> list[dict]:
    """The speed targets boidlab holds itself to (those this run measured), each with the
    figure measured and whether it is met."""
    targets: list[dict] = []

    def add(target: str, measured: float, bound: float, at_most: bool = False) -> None:
        met = measured <= bound if at_most else measured >= bound
        targets.append({"target": target, "measured": measured, "bound": bound, "met": met})

    big = _fast(rows, 65536, "uniform")
    if big is not None:
        add("Reynolds agent-steps/s at 65536 uniform >= 5,000,000", big["rules_rate"], 5e6)
    fast_batch = [b for b in batch if b["method"] == "fast"]
    if fast_batch and fast_batch[0]["worlds"] == 4096 and world_size == 16:
        add(
            "Reynolds agent-steps/s, 4096 worlds of 16 >= 10,000,000",
            fast_batch[0]["rules_rate"],
            1e7,
        )
    mid = _fast(rows, 4096, "uniform")
    if mid is not None:
        add("Q-learning decisions/s at 4096 uniform >= 1,000,000", mid["q_rate"], 1e6)
        if peers and peers[0]["n"] == 4096:
            add(
                "Reynolds at 4096 against Mesa >= 500x",
                mid["rules_rate"] / peers[0]["rules_rate"],
                500,
            )
    clumped = _fast(rows, 4096, "clustered")
    if clumped is not None:
        add("Q-learning decisions/s at 4096 clustered >= 300,000", clumped["q_rate"], 3e5)
    scaling = flat_cost(rows)
    if scaling is not None and scaling["large"] == 65536:
        add("Reynolds cost per agent-step, 65536 against 4096 <= 2", scaling["rules"], 2, True)
        add("Q-learning cost per agent-step, 65536 against 4096 <= 2", scaling["q"], 2, True)
    return targets


def machine() -> dict[str, object]:
    """What ran the benchmark (and the heap headroom it kept, see boidlab.core.heap)."""
    import scipy

    from boidlab.core.heap import headroom

    info: dict[str, object] = {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "boidlab": __version__,
        "heap_headroom_mb": headroom(),
    }
    try:
        import numba

        info["numba"] = numba.__version__
    except ImportError:
        info["numba"] = None
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table; write the JSON."""
    from boidlab.core.heap import keep_headroom

    keep_headroom()
    parser = argparse.ArgumentParser(prog="boidlab bench", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 256, 4096, 65536])
    parser.add_argument(
        "--seconds",
        type=float,
        default=1.0,
        help="time per measurement: the best of 3 runs of a third of it (1)",
    )
    parser.add_argument(
        "--cluster-limit", type=int, default=4096, help="largest flock also timed clustered (4096)"
    )
    parser.add_argument(
        "--worlds",
        type=int,
        default=4096,
        help="also time this many worlds of --world-size birds as one batch (0: skip)",
    )
    parser.add_argument("--world-size", type=int, default=16, help="birds per world (16)")
    parser.add_argument(
        "--peers",
        action="store_true",
        help="also time Mesa's boid flockers at the largest size up to 4096 (needs mesa)",
    )
    parser.add_argument(
        "--json", help="where to write the figures (default runs/bench-<date-time>.json)"
    )
    args = parser.parse_args(argv)
    if args.json is None:  # a run's output goes into runs/, never beside the code
        args.json = f"runs/bench-{time.strftime('%Y%m%d-%H%M%S')}.json"
    from boidlab.core.errors import BoidlabError

    problem = _bad_arguments(args)
    if problem:
        print(f"boidlab bench: error: {problem}", file=sys.stderr)
        return 2
    try:
        return _run_and_report(args)
    except BoidlabError as exc:
        print(f"boidlab bench: error: {exc}", file=sys.stderr)
        return 2


def _bad_arguments(args: argparse.Namespace) -> str | None:
    """One sentence naming the first bad option, or None."""
    if any(n < 2 for n in args.sizes):
        return f"--sizes must all be at least 2 (a leader and one bird), got {args.sizes}"
    if any(n > 10**7 for n in args.sizes):
        return f"--sizes must all be at most 10,000,000, got {args.sizes}"
    if not 0 < args.seconds <= 3600:
        return f"--seconds must be above 0 and at most 3600, got {args.seconds}"
    if os.path.isdir(args.json):
        return f"--json {args.json!r} is a folder; name a file"
    if not 0 <= args.worlds <= 10**6:
        return f"--worlds must be from 0 to 1,000,000, got {args.worlds}"
    if not 2 <= args.world_size <= 10**5:
        return f"--world-size must be from 2 to 100,000, got {args.world_size}"
    return None


def _run_and_report(args: argparse.Namespace) -> int:
    """The benchmark itself: time, print, write."""
    info = machine()
    rows = run(args.sizes, args.seconds, ("reference", "fast"), args.cluster_limit)
    print(
        f"machine: {info['cpu']}, {info['cores']} cores; Python {info['python']}, "
        f"NumPy {info['numpy']}, SciPy {info['scipy']}, numba {info['numba']}; "
        f"heap headroom {info['heap_headroom_mb'] or 0} MB"
    )
    print(
        f"{'birds':>7} {'layout':>9} {'method':>6} {'rules agent-steps/s':>20} "
        f"{'q decisions/s':>14} {'speed-up (rules, q)':>20}"
    )
    base = {(r["n"], r["layout"]): r for r in rows if r["method"] == "reference"}
    for r in rows:
        ref = base[(r["n"], r["layout"])]
        ratio = f"{r['rules_rate'] / ref['rules_rate']:.2f}x, {r['q_rate'] / ref['q_rate']:.2f}x"
        print(
            f"{r['n']:>7} {r['layout']:>9} {r['method']:>6} {r['rules_rate']:>20,.0f} "
            f"{r['q_rate']:>14,.0f} {ratio:>20}"
        )
    batch = []
    if args.worlds > 0:
        for method in ("reference", "fast"):
            rate = batch_rules_rate(args.worlds, args.world_size, args.seconds, method)
            batch.append(
                {"worlds": args.worlds, "n": args.world_size, "method": method, "rules_rate": rate}
            )
        ratio = batch[1]["rules_rate"] / batch[0]["rules_rate"]
        print(
            f"{args.worlds} worlds of {args.world_size}, one batch: Reynolds "
            f"{batch[0]['rules_rate']:,.0f} agent-steps/s world by world (reference), "
            f"{batch[1]['rules_rate']:,.0f} batched (fast), {ratio:.2f}x"
        )
    peers = []
    if args.peers:
        sizes = [n for n in args.sizes if n <= 4096] or [min(args.sizes)]
        n = max(sizes)
        rate, version = mesa_rate(n, args.seconds)
        ours = max(
            r["rules_rate"]
            for r in rows
            if r["n"] == n and r["layout"] == "uniform" and r["method"] == "fast"
        )
        peers.append({"peer": f"mesa {version} boid_flockers", "n": n, "rules_rate": rate})
        print(
            f"Mesa {version} boid flockers, {n} birds: {rate:,.0f} agent-steps/s; "
            f"boidlab's fast Reynolds step is {ours / rate:,.0f}x that"
        )
    scaling = flat_cost(rows)
    if scaling is not None:
        print(
            f"cost per agent-step (fast, uniform), {scaling['large']} birds against "
            f"{scaling['small']}: Reynolds {scaling['rules']:.2f}x, Q-learning "
            f"{scaling['q']:.2f}x (1.00x: O(N))"
        )
    targets = check_targets(rows, batch, peers, args.world_size)
    if targets:
        print("targets:")
        for t in targets:
            mark = "met" if t["met"] else "NOT met"
            value = f"{t['measured']:,.0f}" if t["measured"] >= 100 else f"{t['measured']:.2f}"
            print(f"  {t['target']}: {value} ({mark})")
    from boidlab.io.atomic import write_text

    payload = {
        "machine": info,
        "rows": rows,
        "batch": batch,
        "peers": peers,
        "scaling": scaling,
        "targets": targets,
    }
    write_text(args.json, json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
