"""Sweeps: the table, local against Ray, resuming, failed trials and bad sweep files."""

import csv

import pytest

import boidlab.sweeps.runner as runner
import boidlab.sweeps.trials as trials
from boidlab.cli.main import main
from boidlab.sweeps import load_spec, run_sweep

SMALL = """
experiment = "follow"
seeds = 2
eval_steps = 120
[settings]
episodes = 2
steps = 60
[grid]
policy = ["q", "random"]
"""


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def table(folder):
    with open(folder / "results.csv") as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


def test_local_sweep_writes_one_row_per_trial(small, tmp_path):
    spec = load_spec(small)
    result = run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    rows = table(tmp_path / "out")
    assert len(rows) == 4 and {r["policy"] for r in rows} == {"q", "random"}
    assert all(r["status"] == "ok" for r in rows)
    # the fixed settings and what ran them are columns of every row
    assert all(r["episodes"] == "2" and r["steps"] == "60" for r in rows)
    assert all(r["boidlab_version"] for r in rows)
    assert len({r["seed"] for r in rows}) == 2  # the same seeds for every setting
    for name in ("results.parquet", "summary.md", "summary.json", "sweep.png"):
        assert (tmp_path / "out" / name).exists()
    assert [e["setting"]["policy"] for e in result["summary"]] == ["q", "random"]
    import pyarrow.parquet as pq

    assert pq.read_table(tmp_path / "out" / "results.parquet").num_rows == 4


def test_local_and_ray_give_the_same_table(small, tmp_path):
    pytest.importorskip("ray")
    spec = load_spec(small)
    import signal

    run_sweep(spec, tmp_path / "local", workers=2, progress=False)
    before = signal.getsignal(signal.SIGTERM)
    run_sweep(spec, tmp_path / "ray", backend="ray", workers=2, progress=False)
    assert table(tmp_path / "local") == table(tmp_path / "ray")
    # Ray installs its own SIGTERM handler; the sweep puts this process's back (else a
    # SIGTERM to a test run or a script is swallowed)
    assert signal.getsignal(signal.SIGTERM) == before


def test_an_interrupted_sweep_resumes_without_repeating_trials(small, tmp_path, monkeypatch):
    spec = load_spec(small)
    real = runner.run_trial
    calls = []

    def interrupted(trial):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(trial.key)
        return real(trial)

    monkeypatch.setattr(runner, "run_trial", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert len(list((tmp_path / "out" / "trials").glob("*.json"))) == 2

    again = []
    monkeypatch.setattr(runner, "run_trial", lambda t: again.append(t.key) or real(t))
    run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    assert len(again) == 2 and not set(again) & set(calls)
    assert len(table(tmp_path / "out")) == 4


def test_a_trial_that_raises_is_recorded_and_the_others_go_on(small, tmp_path, monkeypatch):
    real = trials._metrics

    def fragile(experiment, config, own, seed, steps):
        if own["policy"] == "random":
            raise RuntimeError("boom")
        return real(experiment, config, own, seed, steps)

    monkeypatch.setattr(trials, "_metrics", fragile)
    result = run_sweep(load_spec(small), tmp_path / "out", workers=1, progress=False)
    rows = table(tmp_path / "out")
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed"]
    assert rows[2]["error"] == "RuntimeError: boom"
    assert [e["failed"] for e in result["summary"]] == [0, 2]


@pytest.mark.parametrize(
    "text, message",
    [
        ('experiment = "follow"\nseeds = 2\n[grid]\n"q.gamm" = [0.5]', "unknown field 'q.gamm'"),
        ('experiment = "follow"\nseeds = 2\n[grid]\nepisodes = ["ten"]', "episodes must be int"),
        ('experiment = "follow"\nseeds = 2\n[grid]\n', "the grid is empty"),
        ('experiment = "follow"\nseeds = 2\n[grid]\nsteps = []', "non-empty list"),
        ('experiment = "swim"\nseeds = 2\n[grid]\nsteps = [1]', "experiment must be one of"),
        ('experiment = "flock"\nseeds = 2\n[grid]\nsize = [1]', "flock size must be"),
        ('experiment = "follow"\nseeds = 2\nfoo = 1\n[grid]\nsteps = [1]', "unknown key 'foo'"),
        ('experiment = "follow"\nseeds = 2\n[grid]\n"q.gamma" = [2.0]', "gamma"),
        ("experiment = ", "not valid TOML"),
    ],
)
def test_bad_sweep_files(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()  # nothing ran


def test_the_cli_runs_a_sweep_and_prints_the_summary(small, tmp_path, capsys):
    argv = ["sweep", str(small), "--out", str(tmp_path / "o"), "--workers", "1", "--quiet"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| policy | trials | failed | ideal_distance |" in out and "4 trials (0 failed)" in out


def _die(trial):
    import os

    os._exit(1)  # a worker killed mid-trial


def test_a_killed_worker_stops_the_sweep_with_a_message_and_keeps_what_finished(
    small, tmp_path, monkeypatch
):
    from boidlab.core.errors import BoidlabError

    spec = load_spec(small)
    first = spec.trials()[0]
    runner._save(tmp_path / "out", trials.run_trial(first))
    monkeypatch.setattr(runner, "run_trial", _die)
    with pytest.raises(BoidlabError, match="worker process died"):
        run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    assert (tmp_path / "out" / "trials" / f"{first.key}.json").exists()
    monkeypatch.undo()
    run_sweep(spec, tmp_path / "out", workers=2, progress=False)
    assert len(table(tmp_path / "out")) == 4


def test_a_features_setting_starts_from_that_learners_recipe_as_the_cli_does():
    from dataclasses import replace

    from boidlab.tasks.flock import FlockConfig, flock_v7_config

    config, _ = trials.build("flock", {"features": "flock-v7", "crowd_size": 64})
    assert config == replace(flock_v7_config(), crowd_size=64)
    # A feature set without a recipe of its own, and no features, start from the defaults.
    assert trials.build("flock", {"features": "flock-v2"})[0] == FlockConfig(features="flock-v2")
    assert trials.build("flock", {"episodes": 3})[0] == FlockConfig(episodes=3)


@pytest.mark.parametrize(
    "name", ["flock-size", "too-close-factor", "eval-exploration", "flock-v7-spacing"]
)
def test_every_example_sweep_parses(name):
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / f"{name}.toml"
    spec = load_spec(path)
    assert spec.trials() and spec.metric


@pytest.mark.parametrize(
    ("values", "joined"), [(["q", "random", "rules"], False), ([3, 16, 64], True)]
)
def test_a_categorical_setting_is_drawn_as_points_a_numeric_one_as_a_line(
    tmp_path, monkeypatch, values, joined
):
    import boidlab.viz.plots as plots
    from boidlab.metrics.stats import summarize

    drawn = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: drawn.append(fig))
    name = "policy" if isinstance(values[0], str) else "size"
    summary = [
        {"setting": {name: v}, "metrics": {"separation": summarize([1.0 + i, 2.0 + i, 3.0])}}
        for i, v in enumerate(values)
    ]
    result = {"experiment": "flock", "metric": "separation", "swept": [name]}
    plots.plot_sweep(tmp_path / "s.png", {**result, "summary": summary})
    (ax,) = drawn[0].axes
    (bars,) = ax.containers  # one errorbar: the means and their intervals
    assert (bars.lines[0].get_linestyle() != "None") == joined
    assert sum(len(c.get_offsets()) for c in ax.collections if hasattr(c, "get_offsets")) >= 9
