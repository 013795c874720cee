"""``boidlab``: train, evaluate and reproduce the paper's experiments.

A mistake in what was asked for (a bad value, a missing file) is reported as
one sentence on stderr with exit code 2 and no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import Any

from boidlab import __version__
from boidlab.core.errors import BoidlabError
from boidlab.tasks.registry import TASKS, get_task
from boidlab.tasks.spec import TaskSpec

EXIT_USAGE = 2


def _main_thread() -> bool:
    """Whether this is the main thread (only it may install signal handlers)."""
    import threading

    return threading.current_thread() is threading.main_thread()


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors as one line, like every other boidlab error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--leader", help="leader flight path: circle, random or line (default random)")
    p.add_argument("--leader-speed", type=float, help="leader speed, units per step (default 2)")
    p.add_argument("--crash-radius", type=float, help="crash radius, world units (default 30)")
    p.add_argument("--max-speed", type=float, help="largest bird speed, units per step (3)")
    p.add_argument(
        "--predict-others",
        help="place the others at their 'current' positions or 'extrapolate' them one step",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set any configuration field, e.g. --set reward.crash=-50 (repeatable)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _task_commands(sub: Any) -> None:
    """``train TASK`` and ``eval TASK`` for every task of the registry."""
    train = sub.add_parser("train", help="train a Q-learning policy")
    train_sub = train.add_subparsers(dest="experiment", required=True, parser_class=_Parser)
    ev = sub.add_parser("eval", help="evaluate a policy and print its metrics")
    ev_sub = ev.add_subparsers(dest="experiment", required=True, parser_class=_Parser)
    for spec in TASKS.values():
        _eval_command(ev_sub, spec)
        if not spec.trains:
            continue
        section = _section(spec.config(), spec)
        tp = train_sub.add_parser(spec.name, help=spec.summary)
        tp.add_argument("--features", help=f"feature set (default {section.features})")
        tp.add_argument(
            "--episodes", type=int, help=f"training {spec.train_unit}s ({section.episodes})"
        )
        tp.add_argument("--steps", type=int, help=f"steps per {spec.train_unit} ({section.steps})")
        tp.add_argument("--seed", type=int, default=0, help="root seed (0)")
        tp.add_argument("--gamma", type=float, help="discount factor (0.75)")
        tp.add_argument("--epsilon", type=float, help="exploration rate while training (0.2)")
        tp.add_argument("--eta0", type=float, help="step size scale: eta_t = eta0 / sqrt(t) (0.1)")
        if spec.deep:
            tp.add_argument(
                "--learner",
                default="linear",
                help="linear (the paper's) or dqn (needs boidlab[deep])",
            )
        for option in spec.options:
            if option.train_default is not None:
                tp.add_argument(
                    option.flag,
                    type=option.kind,
                    default=option.train_default,
                    help=option.train_help or option.help,
                )
        tp.add_argument(
            "--out", help=f"output folder (default runs/train-{spec.name}-<features>-seed<S>)"
        )
        _common(tp)


def _eval_command(ev_sub: Any, spec: TaskSpec) -> None:
    """``eval TASK``."""
    ep = ev_sub.add_parser(spec.name, help=spec.summary)
    policies = [*spec.policies, *(["dqn"] if spec.deep else [])]
    ep.add_argument("--policy", default="q", help=f"{', '.join(policies)} (default q)")
    ep.add_argument("--weights", help="weights.json of a q policy, model.json of a dqn one")
    ep.add_argument("--features", help="feature set the weights must have been trained for")
    ep.add_argument(
        "--steps",
        type=int,
        default=spec.eval_steps,
        help=f"evaluation steps ({spec.eval_steps})",
    )
    ep.add_argument("--epsilon", type=float, default=0.0, help="exploration rate (0)")
    ep.add_argument("--seed", type=int, default=0, help="seed of the run's start and leader (0)")
    for option in spec.options:
        ep.add_argument(option.flag, type=option.kind, default=option.default, help=option.help)
    ep.add_argument("--trajectory", help="write the run to this .npz file")
    ep.add_argument(
        "--record", help="render the run to FILE.gif or FILE.mp4 (as boidlab replay does)"
    )
    ep.add_argument("--json", action="store_true", help="print the metrics as JSON")
    _common(ep)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``boidlab`` program."""
    parser = _Parser(
        prog="boidlab",
        description="Learn flocking behaviour with Q-learning; reproduce the paper's results.",
    )
    parser.add_argument("--version", action="version", version=f"boidlab {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    _task_commands(sub)

    vw = sub.add_parser("view", help="watch a simulation live (needs boidlab[viewer])")
    vw.add_argument("experiment", help=", ".join(TASKS))
    vw.add_argument("--policy", default="q", help="q, rules or random (maze: also rules-walls)")
    vw.add_argument("--weights", help="weights.json of a q policy (default: the shipped ones)")
    vw.add_argument("--size", type=int, default=16, help="flock size, leader included (16)")
    vw.add_argument("--maze", default="test", help="maze file, or train / test (default test)")
    vw.add_argument(
        "--noise",
        default="none",
        help="flock: sense through KIND:STRENGTH[:track] (default none)",
    )
    vw.add_argument("--epsilon", type=float, default=0.0, help="exploration rate (0; e toggles)")
    vw.add_argument("--seed", type=int, default=0, help="seed (0; r resets with the next)")
    vw.add_argument("--compare", action="store_true", help="learned and rules side by side")
    vw.add_argument("--headless", action="store_true", help="no window (with --record)")
    vw.add_argument("--frames", type=int, default=120, help="frames to record headless (120)")
    vw.add_argument(
        "--record", help="write the frames to FILE.gif or FILE.mp4, or the last one to FILE.png"
    )
    vw.add_argument("--speed", type=int, default=1, help="simulation steps per frame (1)")
    vw.add_argument("--window", default="1100x700", help="window size WxH (1100x700)")
    _common(vw)

    sub.add_parser("bench", help="time the steps (see boidlab bench --help)", add_help=False)

    cf = sub.add_parser("config", help="list every configuration field of a task")
    cf.add_argument("task", nargs="?", help=f"{', '.join(TASKS)} (default: all)")
    cf.add_argument("--json", action="store_true", help="print the fields as JSON")

    mz = sub.add_parser("maze", help="maze files")
    mz_sub = mz.add_subparsers(dest="experiment", required=True, parser_class=_Parser)
    mc = mz_sub.add_parser("check", help="validate a maze file and print its plan")
    mc.add_argument("file", help="maze file (or train / test)")

    rp = sub.add_parser("reproduce", help="run the paper's experiments into one report")
    rp.add_argument(
        "experiments",
        nargs="*",
        help="follow, flock, maze, split, noise, deep, biology (default: all whose extras are "
        "installed)",
    )
    rp.add_argument("--seeds", type=int, default=5, help="number of seeds (5)")
    rp.add_argument(
        "--full",
        action="store_true",
        help="longer runs: boidlab's protocol trains 100 episodes of 1200 steps (slower)",
    )
    rp.add_argument(
        "--protocol",
        default="both",
        help="boidlab (boidlab's own choices), authors (as the authors' code did: "
        "follow, flock and maze) or both (default)",
    )
    rp.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="authors.FIELD=VALUE",
        help="change a setting of the authors' protocol, e.g. "
        "authors.second_is_nearest=false (see docs/paper.md; repeatable)",
    )
    rp.add_argument("--out", help="output folder (default runs/reproduce-<date-time>)")
    rp.add_argument("--workers", type=int, help="processes to use (default: all cores)")
    rp.add_argument("--quiet", action="store_true", help="no progress bars")

    md = sub.add_parser(
        "model", help="fly a classic model of collective motion and print its order"
    )
    md_sub = md.add_subparsers(dest="model", required=True, parser_class=_Parser)
    for name, about in (
        (
            "vicsek",
            "Vicsek et al. 1995 in a periodic box (fields: radius, speed, noise, periodic)",
        ),
        (
            "couzin",
            "Couzin et al. 2002 in 2D (fields: repulsion, orientation, attraction, "
            "field_of_view, turning_rate, speed, noise, tau)",
        ),
    ):
        mp = md_sub.add_parser(name, help=about)
        mp.add_argument("--birds", type=int, default=100, help="flock size (100)")
        mp.add_argument("--steps", type=int, default=1000, help="steps to fly (1000)")
        mp.add_argument("--seed", type=int, default=0, help="seed (0)")
        mp.add_argument(
            "--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
            help="change a field of the model, e.g. noise=2.5 (repeatable)",
        )  # fmt: skip
        if name == "vicsek":
            mp.add_argument("--density", type=float, default=4.0, help="birds per unit area (4)")
        else:
            mp.add_argument(
                "--topological", type=int, metavar="K",
                help="heed the K nearest visible birds (1 <= K < birds), not the zones",
            )  # fmt: skip

    rpl = sub.add_parser("replay", help="render a saved trajectory (.npz) as a GIF or MP4")
    rpl.add_argument("trajectory", help="a .npz written by boidlab eval ... --trajectory")
    rpl.add_argument("--record", required=True, help="write the frames to FILE.gif or FILE.mp4")
    rpl.add_argument("--every", type=int, help="draw every Kth step (default: at most 300 frames)")
    rpl.add_argument("--fps", type=int, default=12, help="frames a second (12)")

    sw = sub.add_parser("sweep", help="run a grid of settings over seeds (a sweep file)")
    sw.add_argument("spec", help="sweep file (TOML), e.g. examples/flock-size.toml")
    sw.add_argument("--backend", default="local", help="local (processes here) or ray")
    sw.add_argument("--workers", type=int, help="trials at once (default: all cores)")
    sw.add_argument("--address", help="with --backend ray: join this Ray cluster (host:port)")
    sw.add_argument("--out", help="output folder (default runs/sweep-<name>); reuse it to resume")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _section(config: Any, spec: TaskSpec) -> Any:
    """The part of a task's configuration that holds its learner, world and leader (the
    whole of it, or its ``spec.section``: the obstacle course's flock)."""
    return getattr(config, spec.section) if spec.section else config


def _with_section(config: Any, spec: TaskSpec, section: Any) -> Any:
    """``config`` with its learner's section replaced."""
    return replace(config, **{spec.section: section}) if spec.section else section


def _configure(config: Any, args: argparse.Namespace, spec: TaskSpec) -> Any:
    """``config`` with the common options and --set applied (an option for a section
    the task does not have, such as --leader where there is no leader, is an error)."""
    from boidlab.core.overrides import apply_overrides

    section = _section(config, spec)
    changes: dict[str, Any] = {}
    world = {
        "crash_radius": args.crash_radius,
        "max_speed": args.max_speed,
        "predict_others": args.predict_others,
    }
    leader = {"path": args.leader, "speed": args.leader_speed}
    train = args.command == "train"  # eval's --epsilon is its policy's, not the learner's
    q = {n: getattr(args, n) if train else None for n in ("gamma", "epsilon", "eta0")}
    for name, given in (("world", world), ("leader", leader), ("q", q)):
        given = {k: v for k, v in given.items() if v is not None}
        if not given:
            continue
        if not hasattr(section, name):
            flag = "--" + next(iter(given)).replace("_", "-")
            raise BoidlabError(f"{flag}: the {spec.name} task has no {name} settings")
        changes[name] = replace(getattr(section, name), **given)
    config = _with_section(config, spec, replace(section, **changes))
    return apply_overrides(config, args.overrides)


def _task_config(args: argparse.Namespace, spec: TaskSpec, **train: object) -> Any:
    """The task's configuration: its defaults (or the recipe of the learner that
    --features, or a --set features=, names), ``train``'s values where given (features,
    episodes, steps of its learner), the common options and --set."""
    from boidlab.core.overrides import assigned

    given = {k: v for k, v in train.items() if v is not None}
    features = assigned(args.overrides, "features", given.get("features"))
    config = spec.base_config(features)
    if given:
        config = _with_section(config, spec, replace(_section(config, spec), **given))
    return _configure(config, args, spec)


def _options(args: argparse.Namespace, spec: TaskSpec, *, train: bool = False) -> dict[str, Any]:
    """The run's options from their flags, checked."""
    given = {
        o.name: getattr(args, o.name)
        for o in spec.options
        if (o.train_default is not None or not train) and hasattr(args, o.name)
    }
    return spec.options_for(given, train=train)


MAX_STEPS = 10**7
"""Most steps one run may take (a few hours; its per-step records fit in memory)."""

_LIMITS: dict[str, tuple[int, int]] = {
    "seed": (0, 2**63 - 1),
    "seeds": (1, 1000),
    "steps": (1, MAX_STEPS),
    "episodes": (1, 10**6),
    "frames": (1, 10**6),
    "size": (0, 10**6),  # 0: training's "the configuration's own"; a run checks its own
    "speed": (1, 10**4),
    "workers": (1, 1024),
}
"""The range of each whole-number flag, where it is given."""


def _check_numbers(args: argparse.Namespace) -> None:
    """Every whole-number flag inside its range, and every number flag finite: a mistake
    is one sentence naming the flag, before anything runs."""
    for name, value in vars(args).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(value, float) and not math.isfinite(value):
            raise BoidlabError(f"{flag} must be a finite number, got {value}")
        if name in _LIMITS and isinstance(value, int) and not isinstance(value, bool):
            lo, hi = _LIMITS[name]
            if not lo <= value <= hi:
                raise BoidlabError(
                    f"{flag} must be a whole number from {lo} to {hi:,}, got {value}"
                )


def _write_curve(out: Path, rewards: Any, td: Any) -> None:
    from boidlab.io.atomic import write_text
    from boidlab.viz.plots import plot_single_curve

    rows = ["episode,total_reward,mean_abs_td_error"]
    rows += [f"{e + 1},{r:.6g},{t:.6g}" for e, (r, t) in enumerate(zip(rewards, td, strict=True))]
    write_text(out / "learning_curve.csv", "\n".join(rows) + "\n")
    plot_single_curve(out / "learning_curve.png", rewards, td)


def _print_weights(policy: Any, what: str) -> None:
    names = policy.feature_set.feature_names
    weights = ", ".join(f"{n}={w:.4g}" for n, w in zip(names, policy.weights_, strict=True))
    print(f"trained {what}: {weights}")


def _learner(args: argparse.Namespace, features: str, q: Any) -> Any:
    """A fresh DQN learner for ``--learner dqn`` (None for the linear one)."""
    if args.learner == "linear":
        return None
    if args.learner != "dqn":
        raise BoidlabError(f"--learner must be linear or dqn, got {args.learner!r}")
    from boidlab.features import get_feature_set
    from boidlab.policies.deep import DQNConfig, DQNPolicy

    dqn = DQNConfig(gamma=q.gamma, epsilon=q.epsilon)
    fs = get_feature_set(features)
    return DQNPolicy(fs, dqn, seed=args.seed, epsilon=dqn.epsilon, learning=True)


def _save_dqn(out: Path, policy: Any, config: Any, seed: int, task: str, **extra: Any) -> int:
    from boidlab.core.config import to_dict
    from boidlab.policies.deep import save_dqn

    save_dqn(
        out / "model.json",
        policy,
        seed=seed,
        config={"experiment": task, **to_dict(config), **extra},
    )
    print(
        f"trained a DQN over {policy.feature_set.name} ({policy.n_parameters} parameters, "
        f"{policy.n_updates_} gradient steps, {policy.n_transitions_} transitions)"
    )
    print(f"wrote {out / 'model.json'}, learning_curve.csv and learning_curve.png")
    return 0


def _train(args: argparse.Namespace) -> int:
    from boidlab.io.folders import claim_folder

    spec = get_task(args.experiment)
    config = _task_config(
        args, spec, features=args.features, episodes=args.episodes, steps=args.steps
    )
    section = _section(config, spec)
    options = _options(args, spec, train=True)
    learner = _learner(args, section.features, section.q) if spec.deep else None
    if spec.sensing is not None:  # a learner that cannot sense as asked: say so before training
        from boidlab.policies import LinearQPolicy

        fresh = learner if learner is not None else LinearQPolicy.fresh(section.features, section.q)
        spec.sensed(fresh, 0, options)
    with claim_folder(
        args.out or f"runs/train-{spec.name}-{section.features}-seed{args.seed}"
    ) as out:
        return _train_into(out, args, spec, config, options, learner)


LAST_WEIGHTS = "weights_last.json"
"""Where a learner whose weights were averaged (flock.average_last) also leaves the weights
its training ended with: the unaveraged learner (flock-v6's: flock-v5's)."""


def _stamp(path: Path) -> tuple[int, int, int] | None:
    """The file at ``path`` as (inode, modification time, size), or None where there is none."""
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns, st.st_size


def _train_into(
    out: Path, args: argparse.Namespace, spec: TaskSpec, config: Any, options: Any, learner: Any
) -> int:
    """Train and write the run's files into ``out`` (claimed)."""
    from tqdm import tqdm

    from boidlab.io.weights import WeightsFile, save_weights

    section = _section(config, spec)
    total = getattr(section, "training_episodes", section.episodes)
    curriculum = getattr(section, "follow_config", None)  # a follower to train first
    if curriculum is not None and not options.get("follower_weights") and not args.quiet:
        print(f"training the follower first ({curriculum.episodes} episodes)")
    with tqdm(
        total=total, desc=f"training {spec.name}", unit=spec.train_unit, disable=args.quiet
    ) as bar:

        def progress(_episode: int, reward: float) -> None:
            bar.set_postfix(reward=f"{reward:.0f}")
            bar.update()

        assert spec.train is not None  # only a task that trains has the subcommand
        result = spec.train(config, args.seed, options, progress, learner)
    written = [out / n for n in ("follower.json", "learning_curve.csv", "learning_curve.png")]
    written += [out / "model.json", out / "weights.json", out / LAST_WEIGHTS]
    # What each file was before: a file this run writes (atomically, a new inode) is no
    # longer what it was. Not a clock: a file system's timestamps can lag time.time_ns().
    before = {path: _stamp(path) for path in written}
    try:
        follower = getattr(result, "follower", None)
        if isinstance(follower, WeightsFile):
            save_weights(out / "follower.json", follower)
        _write_curve(out, result.episode_rewards, result.episode_td_errors)
        simple = {k: v for k, v in options.items() if isinstance(v, int | float | str) and v != ""}
        if learner is not None:
            return _save_dqn(out, learner, config, args.seed, spec.name, **simple)
        save_weights(out / "weights.json", spec.weights(result, config, args.seed, options))
        averaged = getattr(result, "last_weights", None) is not None
        if averaged:  # the same training's last weights: the learner it averages
            from boidlab.tasks.flock import unaveraged

            twin = _with_section(config, spec, unaveraged(section))  # the course's flock
            last = spec.weights(result.unaveraged(), twin, args.seed, options)
            save_weights(out / LAST_WEIGHTS, last)
    except BaseException:  # a full disk: none of this run's files, rather than some of them
        for path in written:
            if path.exists() and _stamp(path) != before[path]:
                path.unlink()
        raise
    _print_weights(result.policy, f"{section.features} over {total} {spec.train_unit}s")
    also = f", {LAST_WEIGHTS} (its last weights, unaveraged)" if averaged else ""
    print(f"wrote {out / 'weights.json'}{also}, learning_curve.csv and learning_curve.png")
    return 0


def _eval_inputs(args: argparse.Namespace, spec: TaskSpec) -> Any:
    """Check the options every ``eval`` shares; return the q policy's weights (or None)."""
    from boidlab.core.config import require_choice, require_probability
    from boidlab.features import get_feature_set
    from boidlab.io.weights import load_weights

    policies = (*spec.policies, *(("dqn",) if spec.deep else ()))
    require_choice("eval", "policy", args.policy, policies)
    require_probability("eval", epsilon=args.epsilon)
    if args.trajectory is not None and not args.trajectory.endswith(".npz"):
        raise BoidlabError(f"--trajectory must name a .npz file, got {args.trajectory!r}")
    if args.trajectory is not None and Path(args.trajectory).is_dir():
        raise BoidlabError(f"--trajectory {args.trajectory!r} is a folder; name a .npz file")
    if args.record is not None:
        _check_recording(args.record)
    if args.features is not None:
        get_feature_set(args.features)
    task = spec.weights_kind
    if args.policy == "dqn":
        from boidlab.policies.deep import load_dqn

        if args.weights is None:
            raise BoidlabError(
                f"the dqn policy needs --weights FILE (train one with: "
                f"boidlab train {spec.name} --learner dqn)"
            )
        return load_dqn(args.weights, task=task)
    if args.policy != "q":
        if args.weights is not None:
            raise BoidlabError(f"--weights is only used by the q policy, not {args.policy}")
        return None
    if args.weights is None:
        raise BoidlabError(
            f"the q policy needs --weights FILE (train one with: boidlab train {spec.name})"
        )
    return load_weights(args.weights, features=args.features, task=task)


def _made(args: argparse.Namespace, make: Any, config: Any, weights: Any) -> Any:
    """The policy to evaluate: the loaded DQN as it is, else ``make``'s."""
    if args.policy == "dqn":
        weights.epsilon = args.epsilon
        return weights
    return make(args.policy, config, weights=weights, epsilon=args.epsilon)


def _finish_eval(
    args: argparse.Namespace,
    episode: Any,
    totals: dict[str, float],
    header: str,
    descriptions: dict[str, str],
    formats: dict[str, str],
    *,
    arrays: dict[str, Any] | None = None,
    provenance: dict[str, Any] | None = None,
    **info: Any,
) -> None:
    """Write the trajectory if asked, then print the metrics: JSON with --json, else a table.

    formats: metric -> format spec of its value; arrays: extra trajectory arrays;
    provenance: what made the run, stored in the trajectory; info: extra fields of the
    JSON line.
    """
    from boidlab.io.trajectory import save_trajectory

    if args.trajectory:
        save_trajectory(
            args.trajectory, episode, episode.final.roles == 0, provenance, **(arrays or {})
        )
    if args.json:
        finite = {k: (v if math.isfinite(v) else None) for k, v in totals.items()}
        line = {"policy": args.policy, **info, "steps": args.steps, "metrics": finite}
        print(json.dumps(line, allow_nan=False))
        return
    print(header)
    for m, v in totals.items():
        print(f"  {m:<20} {format(v, formats[m]):>12}   {descriptions[m]}")
    if args.trajectory:
        print(f"wrote {args.trajectory}")


def _eval(args: argparse.Namespace) -> int:
    from boidlab.io.weights import WeightsFile

    spec = get_task(args.experiment)
    options = _options(args, spec)
    weights = _eval_inputs(args, spec)
    config = _task_config(args, spec)
    if isinstance(weights, WeightsFile):
        config = spec.adapt(config, weights, args.overrides)
    policy = _made(args, spec.make_policy, config, weights)
    episode = spec.run(
        config,
        policy,
        args.seed,
        args.steps,
        {**options, "weights": weights},
        record=bool(args.trajectory or args.record),
    )
    totals = spec.summarize(config, episode, options)
    arrays = spec.track(config, options) if spec.track is not None else None
    info = {o.name: options[o.name] for o in spec.options if o.sweep}
    made = None
    if args.trajectory:
        from boidlab.core.config import to_dict
        from boidlab.io.provenance import provenance

        made = provenance(
            config=to_dict(config),
            seed=args.seed,
            policy=args.policy,
            weights=args.weights,
            experiment=spec.name,
            epsilon=args.epsilon,
            steps=args.steps,
            options=info,
        )
    _finish_eval(
        args,
        episode,
        totals,
        f"{spec.title(options)}: policy {args.policy}, {args.steps} steps, "
        f"epsilon {args.epsilon}, seed {args.seed}",
        dict(spec.metrics),
        dict(spec.formats),
        arrays=arrays,
        provenance=made,
        **info,
    )
    if args.record:
        assert episode.positions is not None and episode.headings is not None
        title = f"{spec.name}, {args.policy}, seed {args.seed}"
        _render(args.record, episode.positions, episode.headings, episode.final.roles == 0,
                title, None, 12, quiet=args.json)  # fmt: skip
    return 0


def _config(args: argparse.Namespace) -> int:
    """``boidlab config [TASK]``: every field of the task's configuration."""
    from boidlab.core.config import describe_fields

    names = [get_task(args.task).name] if args.task else list(TASKS)
    if args.json:
        rows = {
            name: [
                {"name": f, "type": t, "default": v, "help": h}
                for f, t, v, h in describe_fields(get_task(name).config())
            ]
            for name in names
        }
        print(json.dumps(rows if args.task is None else rows[names[0]], indent=1, default=str))
        return 0
    for name in names:
        spec = get_task(name)
        print(f"{name}: {spec.summary} (set any field with --set NAME=VALUE)")
        for field_name, kind, value, text in describe_fields(spec.config()):
            print(f"  {field_name} ({kind}, default {value!r})")
            if text:
                print(f"      {text}")
        options = ", ".join(f"{o.flag} ({o.kind.__name__})" for o in spec.options)
        if options:
            print(f"  run options: {options}")
        print()
    return 0


def _maze_check(args: argparse.Namespace) -> int:
    from boidlab.mazes import resolve_maze
    from boidlab.tasks.maze import MazeConfig, leader_path

    maze = resolve_maze(args.file)
    rows, cols = maze.shape
    if rows * cols >= 100_000:
        print(f"planning the leader's path through {rows * cols:,} cells...", file=sys.stderr)
    path = leader_path(MazeConfig(), maze)
    width, height = maze.size
    print(
        f"maze {maze.name}: {rows} rows x {cols} columns of {maze.cell_size:g} units "
        f"({width:g} x {height:g})"
    )
    print(
        f"  start: row {maze.start[0] + 1}, column {maze.start[1] + 1}; "
        f"goal: row {maze.goal[0] + 1}, column {maze.goal[1] + 1}"
    )
    print(
        f"  planned path: {path.cost * maze.cell_size:.0f} units through the grid "
        f"(clearance {path.clearance} cell), {path.length:.0f} units smoothed into "
        f"{len(path.waypoints)} waypoints"
    )
    return 0


def _view(args: argparse.Namespace) -> int:
    from boidlab.apps.live import LiveSpec
    from boidlab.core.config import require_choice, require_probability

    require_choice("view", "experiment", args.experiment, TASKS)
    require_probability("view", epsilon=args.epsilon)
    if args.headless and not args.record:
        raise BoidlabError("--headless needs --record FILE.gif or FILE.mp4 to write the frames to")
    try:
        width, height = (int(v) for v in args.window.lower().split("x"))
        if width < 200 or height < 150:
            raise ValueError
    except ValueError:
        raise BoidlabError(
            f"--window must be WxH of at least 200x150, got {args.window!r}"
        ) from None
    from boidlab.apps.viewer import SPEEDS, Viewer, record, require_pygame

    require_pygame()
    experiment = args.experiment
    task = get_task(experiment)
    config = _task_config(args, task)
    options = {
        o.name: getattr(args, o.name) for o in task.options if o.sweep and hasattr(args, o.name)
    }
    options = {k: v for k, v in task.options_for(options).items() if k in options}

    def spec(policy: str) -> LiveSpec:
        weights = None
        own = config
        if policy == "q":
            from boidlab.io.weights import load_weights
            from boidlab.reference import reference_weights

            weights = (
                load_weights(args.weights, task=task.weights_kind)
                if args.weights
                else reference_weights(task.weights_kind)
            )
            own = task.adapt(config, weights, args.overrides)
        return LiveSpec(experiment, own, policy, weights, args.epsilon, options)

    policies = ["q", "rules"] if args.compare else [args.policy]
    for policy in policies:
        require_choice("view", "policy", policy, task.policies)
    if args.record and not args.record.lower().endswith((".gif", ".mp4", ".png")):
        raise BoidlabError(f"--record must name a .gif, .mp4 or .png file, got {args.record!r}")
    if args.record and Path(args.record).is_dir():
        raise BoidlabError(f"--record {args.record!r} is a folder; name a .gif or .mp4 file")
    if not args.headless and not _has_display():
        raise BoidlabError(
            "no display to open a window on here; record the run instead with "
            "--headless --record FILE.gif"
        )
    mode = "rgb_array" if args.headless else "human"
    if args.headless:
        os.environ["SDL_VIDEODRIVER"] = "dummy"
    viewer = Viewer(
        [spec(p) for p in policies], seed=args.seed, render_mode=mode, size=(width, height)
    )
    viewer.speed_index = max(i for i, v in enumerate(SPEEDS) if v <= args.speed)
    if args.headless:
        n = record(viewer, args.frames, args.record)
        viewer.close()
        print(f"wrote {n} frames to {args.record}")
        return 0
    viewer.run()
    return 0


def _interrupted(exc: KeyboardInterrupt, kept: str, out: Path, then: str) -> int:
    """Say that a long run stopped, what it kept and how to resume; the exit code (143
    after SIGTERM, 130 after Ctrl-C)."""
    print(
        f"boidlab: interrupted; {kept}: run the same command with --out {out} to {then}",
        file=sys.stderr,
    )
    return 143 if isinstance(exc, Terminated) else 130


def _has_display() -> bool:
    """Whether a window can open: a display on Linux and the like (X11 or Wayland, or an
    SDL video driver chosen by hand); elsewhere assumed."""
    if not sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"))


def _sweep(args: argparse.Namespace) -> int:
    from boidlab.sweeps import load_spec, run_sweep, summary_markdown
    from boidlab.training.parallel import default_workers

    spec = load_spec(args.spec, progress=not args.quiet)
    if args.address and args.backend != "ray":
        raise BoidlabError("--address needs --backend ray")
    out = Path(args.out or f"runs/sweep-{Path(args.spec).stem}")
    workers = args.workers if args.workers is not None else default_workers()
    n = len(spec.trials())
    start = time.perf_counter()
    try:
        result = run_sweep(
            spec,
            out,
            backend=args.backend,
            workers=workers,
            address=args.address,
            progress=not args.quiet,
        )
    except KeyboardInterrupt as exc:
        return _interrupted(exc, f"finished trials are kept in {out}", out, "finish the sweep")
    failed = sum(e["failed"] for e in result["summary"])
    print(summary_markdown(result))
    print(
        f"{n} trials ({failed} failed) in {time.perf_counter() - start:.1f} s on "
        f"{args.backend}; wrote {out}/results.csv, results.parquet, summary.md, sweep.png"
    )
    return 0


MAX_REPLAY_FRAMES = 300
"""Frames ``boidlab replay`` draws by default (every Kth step, K as small as that allows)."""


def _replay(args: argparse.Namespace) -> int:
    """``boidlab replay TRAJECTORY --record OUT``: a saved run as a GIF or MP4, the view
    following the flock at one zoom."""
    import numpy as np

    from boidlab.io.trajectory import load_provenance

    _check_recording(args.record)
    if args.fps < 1:
        raise BoidlabError(f"--fps must be at least 1, got {args.fps}")
    try:
        with np.load(args.trajectory) as data:
            positions, headings = data["positions"], data["headings"]
            is_leader = data["is_leader"]
            made = load_provenance(data)
    except FileNotFoundError:
        raise BoidlabError(f"no trajectory file {args.trajectory!r}") from None
    except (OSError, ValueError, KeyError):
        raise BoidlabError(
            f"{args.trajectory!r} is not a boidlab trajectory (a .npz with positions, "
            "headings and is_leader, as boidlab eval --trajectory writes)"
        ) from None
    if positions.shape[0] == 0:
        raise BoidlabError(f"{args.trajectory!r} holds no steps")
    if args.every is not None and args.every < 1:
        raise BoidlabError(f"--every must be at least 1, got {args.every}")
    title = Path(args.trajectory).stem
    if made is not None:
        title = f"{made.get('experiment', 'run')}, {made['policy']}, seed {made['seed']}"
    _render(args.record, positions, headings, np.asarray(is_leader, dtype=bool), title,
            args.every, args.fps)  # fmt: skip
    return 0


def _check_recording(path: str) -> None:
    """A path a run can be rendered to: a .gif or .mp4 file, not a folder."""
    if not path.lower().endswith((".gif", ".mp4")):
        raise BoidlabError(f"--record must name a .gif or .mp4 file, got {path!r}")
    if Path(path).is_dir():
        raise BoidlabError(f"--record {path!r} is a folder; name a .gif or .mp4 file")


def _render(
    path: str,
    positions: Any,
    headings: Any,
    is_leader: Any,
    title: str,
    every: int | None,
    fps: int,
    *,
    quiet: bool = False,
) -> None:
    """A run (T, N, ...) as a GIF or MP4, every ``every``-th step (default: at most
    :data:`MAX_REPLAY_FRAMES` frames), the view following the flock at one zoom."""
    import numpy as np

    from boidlab.viz.plots import animate_flock

    steps = positions.shape[0]
    every = every or max(1, -(-steps // MAX_REPLAY_FRAMES))
    picked = np.arange(0, steps, every)
    animate_flock(path, positions[picked], headings[picked], is_leader, title, fps,
                  steps=picked + 1)  # fmt: skip
    if not quiet:
        print(f"wrote {path} ({picked.size} frames, every {every} of {steps} steps)")


def _model(args: argparse.Namespace) -> int:
    from boidlab.reports.biology import fly_model

    if args.birds < 2:
        raise BoidlabError(f"--birds must be at least 2, got {args.birds}")
    extra = {"density": args.density} if args.model == "vicsek" else {"k": args.topological}
    summary = fly_model(args.model, args.birds, args.steps, args.seed, args.overrides, **extra)
    for name, value in summary.items():
        print(f"{name:20} {value:.4g}")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from boidlab.reports.reproduce import protocols_of, reproduce
    from boidlab.training.parallel import default_workers

    workers = args.workers if args.workers is not None else default_workers()
    protocols = protocols_of(args.protocol)
    authors = _authors_protocol(args.overrides, protocols)
    out = Path(args.out or f"runs/reproduce-{datetime.now().strftime('%Y%m%d-%H%M%S')}")
    parts = ["boidlab reproduce", *dict.fromkeys(args.experiments)]
    parts += [f"--seeds {args.seeds}"] if args.seeds != 5 else []
    parts += ["--full"] if args.full else []
    parts += [f"--protocol {args.protocol}"] if args.protocol != "both" else []
    parts += [f"--set {o}" for o in args.overrides]
    parts += [f"--out {args.out}"] if args.out else []
    try:
        top = reproduce(
            args.experiments,
            out,
            seeds=args.seeds,
            full=args.full,
            workers=workers,
            progress=not args.quiet,
            command=" ".join(parts),
            protocol=args.protocol,
            authors=authors,
        )
    except KeyboardInterrupt as exc:
        return _interrupted(exc, f"what was trained is kept in {out}", out, "go on from there")
    for name, why in top.get("skipped", {}).items():
        print(f"skipped {name}: {why}")
    print(f"wrote {out / 'report.md'}, {out / 'results.json'} and the figures beside them")
    print(f"open {out / 'report.html'}")
    return 0


def _authors_protocol(overrides: list[str], protocols: tuple[str, ...]) -> Any:
    """The authors' protocol with ``--set authors.FIELD=VALUE`` applied; any other section
    is not a protocol's switch, and a switch of a protocol that does not run is refused."""
    from dataclasses import fields

    from boidlab.authors.protocol import SWITCHES, AuthorsProtocol
    from boidlab.core.overrides import apply_overrides

    assignments = []
    for item in overrides:
        section, dot, rest = item.partition("=")[0].partition(".")
        if section == "boidlab":
            raise BoidlabError(
                f"--set {item}: boidlab's protocol has no switches in reproduce; "
                "its settings are the defaults of boidlab train and eval"
            )
        if section != "authors" or not dot or not rest:
            raise BoidlabError(
                f"--set {item}: reproduce takes only the authors' protocol's settings, "
                "as authors.FIELD=VALUE"
            )
        if "authors" not in protocols:
            raise BoidlabError(
                f"--set {item}: the authors' protocol does not run with --protocol boidlab"
            )
        name = rest.partition("=")[0]
        if name not in {f.name for f in fields(AuthorsProtocol)}:
            raise BoidlabError(
                f"--set {item}: the authors' protocol has no setting {name!r}; its switches "
                f"are {', '.join(SWITCHES)} (every setting: docs/paper.md)"
            )
        assignments.append(item.partition(".")[2])
    return apply_overrides(AuthorsProtocol(), assignments, where="--set authors:")


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a scheduler's stop): the run stops as it stops on Ctrl-C."""


def _on_terminate(signum: int, _frame: Any) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the program; return its exit code."""
    import signal

    import numpy as np

    from boidlab.core.heap import keep_headroom

    keep_headroom()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["bench"]:
        from boidlab.bench import main as bench

        return bench(argv[1:])
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed
        return int(exc.code or 0)
    previous = signal.signal(signal.SIGTERM, _on_terminate) if _main_thread() else None
    try:
        # Non-finite numbers are checked where they matter (training stops with a
        # sentence); NumPy's warnings about them would only be noise around it.
        with np.errstate(all="ignore"):
            return _dispatch(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the command ``args`` names; every error a user can cause is one sentence."""
    try:
        _check_numbers(args)
        if args.command == "train":
            return _train(args)
        if args.command == "eval":
            return _eval(args)
        if args.command == "config":
            return _config(args)
        if args.command == "maze":
            return _maze_check(args)
        if args.command == "reproduce":
            return _reproduce(args)
        if args.command == "view":
            return _view(args)
        if args.command == "sweep":
            return _sweep(args)
        if args.command == "model":
            return _model(args)
        if args.command == "replay":
            return _replay(args)
        raise AssertionError(f"no handler for {args.command}")  # argparse allows no other
    except BoidlabError as exc:
        print(f"boidlab: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        print("boidlab: interrupted", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    except MemoryError as exc:
        print(
            f"boidlab: error: not enough memory for this run ({exc or 'out of memory'}); "
            "ask for fewer steps, birds or seeds",
            file=sys.stderr,
        )
        return EXIT_USAGE
    except BrokenPipeError:  # the reader (head, less) stopped reading: nothing to report
        sys.stderr.close()
        return 0
    except OSError as exc:  # one the checks above did not name: the path and the reason
        where = f" {str(exc.filename)!r}" if exc.filename else ""
        print(f"boidlab: error: cannot use{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
