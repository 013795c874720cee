"""Running a sweep: locally in processes or as Ray Tune trials, resumable, into one table.

Each finished trial is saved at once as ``OUT/trials/KEY.json`` (written to a
temporary file, then renamed), so an interrupted sweep loses nothing that
finished; run again with the same ``--out`` it runs only what is missing.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import signal
import sys
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from tqdm import tqdm

from boidlab.core.errors import BoidlabError
from boidlab.io.atomic import atomic_path, copy_file, write_text
from boidlab.io.folders import claim_folder
from boidlab.metrics.stats import format_summary, summarize
from boidlab.sweeps.spec import SweepSpec, Trial, metric_names
from boidlab.sweeps.trials import run_trial
from boidlab.training.parallel import one_thread_each, process_pool, stop_pool

BACKENDS = ("local", "ray")


def _trial_file(out: Path, trial: Trial) -> Path:
    return out / "trials" / f"{trial.key}.json"


def finished(out: Path, trials: list[Trial]) -> dict[str, dict[str, Any]]:
    """Records of the trials already done in ``out``, by key."""
    done: dict[str, dict[str, Any]] = {}
    for trial in trials:
        path = _trial_file(out, trial)
        if path.exists():
            try:
                record = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError):
                record = None
            if _whole_record(record, trial.key):
                done[trial.key] = record
            else:
                print(f"boidlab: {path} is damaged; running that trial again", file=sys.stderr)
    return done


RECORD_KEYS = {"trial": str, "seed": int, "settings": dict, "status": str, "metrics": dict}


def _whole_record(record: Any, key: str) -> bool:
    """Whether ``record`` is a trial record of trial ``key`` with every field it needs."""
    return (
        isinstance(record, dict)
        and all(isinstance(record.get(k), t) for k, t in RECORD_KEYS.items())
        and record["trial"] == key
        and "error" in record
    )


def _save(out: Path, record: dict[str, Any]) -> None:
    write_text(out / "trials" / f"{record['trial']}.json", json.dumps(record, indent=1))


def _run_local(
    pending: list[Trial], workers: int, on_done: Callable[[dict[str, Any]], None]
) -> None:
    if workers <= 1:
        for trial in pending:
            on_done(run_trial(trial))
        return
    with process_pool(workers) as pool:
        futures: set[Future[dict[str, Any]]] = {pool.submit(run_trial, t) for t in pending}
        try:
            while futures:
                done, futures = wait(futures, return_when=FIRST_COMPLETED)
                for f in done:
                    on_done(f.result())
        except BrokenProcessPool:
            raise BoidlabError(
                "a worker process died (killed, or out of memory); the finished trials are "
                "saved: run the sweep again with the same --out to finish it"
            ) from None
        except BaseException:  # stopping (Ctrl-C, kill, a failed save): not for the trials
            stop_pool(pool)
            raise


def _ray_trainable(config: dict[str, Any]) -> dict[str, Any]:
    """A Ray Tune function trainable: one trial, its record as JSON."""
    one_thread_each()
    trial = Trial(**config["trial"])
    return {"record": json.dumps(run_trial(trial))}


def _run_ray(
    pending: list[Trial],
    out: Path,
    workers: int,
    address: str | None,
    on_done: Callable[[dict[str, Any]], None],
) -> None:
    # Ray Tune's console tables would drown boidlab's own progress bar and summary.
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    try:
        import ray
        from ray import tune
    except ImportError:
        raise BoidlabError(
            "--backend ray needs Ray Tune: pip install 'boidlab[distributed]'"
        ) from None

    class SaveEach(tune.Callback):  # the driver saves each trial as it completes
        def on_trial_complete(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
            record = (trial.last_result or {}).get("record")
            if record:
                on_done(json.loads(record))

    started = False
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        else:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.WARNING,
            )
        started = True
    try:
        space = {"trial": tune.grid_search([t.__dict__ for t in pending])}
        tuner = tune.Tuner(
            tune.with_resources(_ray_trainable, {"cpu": 1}),
            param_space=space,
            tune_config=tune.TuneConfig(max_concurrent_trials=workers if not address else None),
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str((out / "ray").resolve()),
                callbacks=[SaveEach()],
                verbose=0,
            ),
        )
        tuner.fit()
    finally:
        if started:
            ray.shutdown()
            # ray.init replaced the SIGTERM handler, and shutdown leaves it in place:
            # put back this process's own (the command line's, which stops the sweep).
            for sig, handler in handlers.items():
                if handler is not None:
                    with contextlib.suppress(ValueError):  # not the main thread
                        signal.signal(sig, handler)


def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run every trial of ``spec`` not yet in ``out``; write the tables; return the summary."""
    if backend not in BACKENDS:
        raise BoidlabError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers < 1:
        raise BoidlabError(f"--workers must be at least 1, got {workers}")
    with claim_folder(out):
        return _run_sweep(spec, out, backend, workers, address, progress)


def _run_sweep(
    spec: SweepSpec, out: Path, backend: str, workers: int, address: str | None, progress: bool
) -> dict[str, Any]:
    _claim(out, spec)
    trials = spec.trials()
    done = finished(out, trials)
    pending = [t for t in trials if t.key not in done]
    bar = tqdm(
        total=len(trials),
        initial=len(done),
        desc=f"sweep ({backend})",
        unit="trial",
        disable=not progress,
        leave=False,
    )

    def on_done(record: dict[str, Any]) -> None:
        _save(out, record)
        done[record["trial"]] = record
        bar.update()

    try:
        if pending and backend == "local":
            _run_local(pending, workers, on_done)
        elif pending:
            _run_ray(pending, out, workers, address, on_done)
    finally:
        bar.close()
    missing = [t for t in trials if t.key not in done]
    if missing:
        raise BoidlabError(
            f"{len(missing)} of {len(trials)} trials did not report; run the sweep again "
            f"with --out {out} to finish them"
        )
    return write_tables(spec, out, [done[t.key] for t in trials])


def _claim(out: Path, spec: SweepSpec) -> None:
    """``out`` belongs to one sweep: refuse to mix two in a folder."""
    stamp = {
        "experiment": spec.experiment,
        "seeds": spec.seeds,
        "eval_steps": spec.eval_steps,
        "settings": spec.settings,
        "grid": spec.grid,
    }
    path = out / "sweep.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old is not None and old != stamp:
            raise BoidlabError(
                f"{out} holds a different sweep; give another --out or remove that folder"
            )
    write_text(path, json.dumps(stamp, indent=1))
    if Path(spec.source).is_file():
        copy_file(spec.source, out / "sweep.toml")


def rows(spec: SweepSpec, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per trial: its key, seed, swept settings, then the fixed ones (each a
    column, so that a row says all it was run with), status, error, wall time, metrics,
    and the boidlab version and git commit that ran it."""
    from boidlab import __version__
    from boidlab.io.provenance import git_commit

    names = metric_names(spec.experiment)
    fixed = [k for k in spec.settings if k not in spec.swept]
    commit = git_commit()
    table = []
    for r in records:
        row = {"trial": r["trial"], "seed": r["seed"]}
        row.update({k: r["settings"].get(k) for k in [*spec.swept, *fixed]})
        row.update({"status": r["status"], "error": r["error"], "wall_s": r.get("wall_s")})
        row.update({m: r["metrics"].get(m) for m in names})
        row.update({"boidlab_version": __version__, "git_commit": commit})
        table.append(row)
    return table


def _csv_text(table: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(table[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(table)
    return buffer.getvalue()


def write_tables(spec: SweepSpec, out: Path, records: list[dict[str, Any]]) -> dict[str, Any]:
    """results.csv and results.parquet (one row per trial), summary.json and summary.md
    (mean and 95% interval per setting), and the main metric against each swept setting."""
    table = rows(spec, records)
    write_text(out / "results.csv", _csv_text(table))
    _write_parquet(out / "results.parquet", table)
    names = metric_names(spec.experiment)
    groups: dict[str, dict[str, Any]] = {}
    for row in table:
        label = json.dumps({k: row[k] for k in spec.swept})
        g = groups.setdefault(label, {"setting": {k: row[k] for k in spec.swept}, "rows": []})
        g["rows"].append(row)
    summary = []
    for g in groups.values():
        ok = [r for r in g["rows"] if r["status"] == "ok"]
        entry = {
            "setting": g["setting"],
            "trials": len(g["rows"]),
            "failed": len(g["rows"]) - len(ok),
        }
        values = {m: [r[m] for r in ok if r[m] is not None] for m in names}
        entry["metrics"] = {m: summarize(values[m]) if values[m] else None for m in names}
        summary.append(entry)
    result = {
        "experiment": spec.experiment,
        "metric": spec.metric,
        "seeds": spec.seeds,
        "swept": spec.swept,
        "settings": spec.settings,
        "summary": summary,
    }
    write_text(out / "summary.json", json.dumps(result, indent=1))
    write_text(out / "summary.md", summary_markdown(result))
    from boidlab.viz.plots import plot_sweep

    plot_sweep(out / "sweep.png", result)
    return result


def _write_parquet(path: Path, table: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for k in table[0]:
        values = [row[k] for row in table]
        try:
            arrays[k] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed kinds: keep them as text
            arrays[k] = pa.array([None if v is None else str(v) for v in values])
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(arrays), tmp)


def summary_markdown(result: dict[str, Any]) -> str:
    """The summary as a Markdown table: one row per setting."""
    metric = result["metric"]
    swept = result["swept"]
    lines = [
        f"# Sweep: {result['experiment']}, {len(result['seeds'])} seeds per setting",
        "",
        f"Mean [95% interval] over seeds; `{metric}` is the main metric.",
        "",
        "| " + " | ".join([*swept, "trials", "failed", metric]) + " |",
        "|" + "---|" * (len(swept) + 3),
    ]
    for entry in result["summary"]:
        value = entry["metrics"][metric] if entry["metrics"] else None
        shown = format_summary(value, ".4g") if value else "-"
        cells = [str(entry["setting"][k]) for k in swept]
        lines.append(
            "| " + " | ".join([*cells, str(entry["trials"]), str(entry["failed"]), shown]) + " |"
        )
    return "\n".join(lines) + "\n"
