"""The command-line program end to end on tiny settings, and every bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from boidlab.cli.main import main
from conftest import assert_readable


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("train")
    code = main(
        [
            "train",
            "follow",
            "--episodes",
            "3",
            "--steps",
            "100",
            "--seed",
            "1",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    return out


def test_train_writes_weights_curve_and_plot(trained):
    data = json.loads((trained / "weights.json").read_text())
    assert data["features"] == "follow-v2"
    assert set(data["weights"]) == {"leader_delta", "leader_inverse_distance", "too_close_inverse"}
    assert data["seed"] == 1 and data["n_updates"] == 300
    assert data["config"]["episodes"] == 3 and data["boidlab_version"]
    rows = (trained / "learning_curve.csv").read_text().splitlines()
    assert rows[0] == "episode,total_reward,mean_abs_td_error" and len(rows) == 4
    assert (trained / "learning_curve.png").stat().st_size > 1000
    assert not [p for p in trained.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_eval_prints_metrics_and_writes_a_trajectory(trained, tmp_path, capsys):
    traj = tmp_path / "run.npz"
    args = ["eval", "follow", "--weights", str(trained / "weights.json"), "--steps", "50"]
    assert main([*args, "--trajectory", str(traj), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["metrics"]) == {
        "good_follows",
        "ideal_distance",
        "crashes",
        "alignment",
        "alignment_circular",
    }
    with np.load(traj) as z:
        assert z["positions"].shape == (50, 2, 2)
        assert z["headings"].shape == (50, 2) and z["speeds"].shape == (50, 2)
        assert z["is_leader"].tolist() == [True, False]
        for name in out["metrics"]:
            assert z[name].shape == (50,)
        assert z["ideal_distance"].sum() == out["metrics"]["ideal_distance"]


@pytest.mark.parametrize("policy", ["rules", "random"])
def test_eval_baselines(policy, capsys):
    assert main(["eval", "follow", "--policy", policy, "--steps", "30", "--leader", "circle"]) == 0
    assert "ideal_distance" in capsys.readouterr().out


def test_reproduce_follow_writes_report_figures_and_results(
    tmp_path, figures, tiny_follow_reproduction
):
    from boidlab.authors.protocol import AuthorsProtocol
    from boidlab.reports.reproduce import reproduce

    reproduce(["follow"], tmp_path, seeds=2, progress=False, authors=AuthorsProtocol.small())
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["experiment"] == "follow" and results["steps"] == 100
    assert results["seeds"] == [0, 1]
    assert {"q", "q_eps0.2", "rules", "random"} <= set(results["policies"])
    for metrics in results["policies"].values():
        for name in (
            "good_follows",
            "ideal_distance",
            "crashes",
            "alignment",
            "alignment_circular",
        ):
            s = metrics[name]
            assert len(s["per_seed"]) == 2 and s["ci95"][0] <= s["mean"] <= s["ci95"][1]
    assert results["paper"]["q"]["ideal_distance"] == 4773
    report = (tmp_path / "report.md").read_text()
    assert "| ideal_distance ↑ | 4773 | 2956 (logged 3956) |" in report
    assert "| ideal_distance ↑ | rules | 2956¹ |" in report  # the three-way table
    assert set(results["authors"]["policies"]) == {"q", "q_published", "rules"}
    assert set(results["authors_definitions"]["policies"]) == set(results["policies"])
    for fig in ("learning_curves.png", "distance.png"):
        assert (tmp_path / "follow" / fig).stat().st_size > 1000
        assert f"follow/{fig}" in report
    weights = sorted(p.name for p in (tmp_path / "follow" / "weights").glob("*.json"))
    assert len(weights) == 6 and weights[:2] == [
        "authors_follow_seed0.json",
        "authors_follow_seed1.json",
    ]
    assert "distance.png" in figures
    for name, fig in figures.items():
        assert_readable(name, fig)


def bad(capsys, *argv):
    code = main(list(argv))
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["eval", "follow", "--policy", "rules", "--crash-radius", "0"],
            "crash_radius must be a number greater than 0, got 0",
        ),
        (["eval", "follow", "--policy", "rules", "--crash-radius", "-5"], "crash_radius"),
        (["eval", "follow", "--policy", "rules", "--leader-speed", "0"], "leader.speed"),
        (["eval", "follow", "--policy", "rules", "--max-speed", "-1"], "max_speed"),
        (
            ["eval", "follow", "--policy", "rules", "--steps", "0"],
            "--steps must be a whole number from 1 to 10,000,000, got 0",
        ),
        (["train", "follow", "--steps", "-3"], "--steps must be"),
        (["train", "follow", "--episodes", "0"], "--episodes must be"),
        (
            ["eval", "follow", "--policy", "boids"],
            "eval.policy must be one of dqn, q, random, rules, got 'boids'",
        ),
        (
            ["train", "follow", "--features", "follow-v9"],
            "follow.features must be one of follow-v1",
        ),
        (
            ["eval", "follow", "--policy", "rules", "--features", "flock-v99"],
            "unknown feature set 'flock-v99'",
        ),
        (
            ["eval", "follow", "--policy", "rules", "--leader", "zigzag"],
            "leader.path must be one of circle, line, random, got 'zigzag'",
        ),
        (
            ["eval", "follow", "--policy", "rules", "--epsilon", "1.5"],
            "epsilon must be between 0 and 1",
        ),
        (["eval", "follow"], "the q policy needs --weights FILE"),
        (
            ["eval", "follow", "--weights", "/nonexistent/w.json"],
            "weights file '/nonexistent/w.json' does not exist",
        ),
        (
            ["eval", "follow", "--policy", "rules", "--set", "reward.crash_penalty=3"],
            "has no field 'crash_penalty'",
        ),
        (
            ["eval", "flock", "--policy", "rules", "--noise", "sonar:1"],
            "noise must be none or KIND:STRENGTH[:track] with KIND one of gaussian, dropout, "
            "delay, fov",
        ),
        (["train", "flock", "--noise", "gaussian"], "noise must be none or KIND:STRENGTH"),
        (
            ["train", "flock", "--features", "flock-v2", "--noise", "delay:2", "--steps", "5"],
            "noisy sensing computes flock-v1, flock-v3, flock-v4, flock-v5, flock-v6, flock-v7, "
            "flock-v8 or flock-v9 features, not flock-v2",
        ),
        (["eval", "flock", "--policy", "rules", "--noise", "fov:400"], "blind angle"),
        (
            ["eval", "flock", "--policy", "random", "--noise", "delay:2"],
            "noisy sensing works with q and rules, not random",
        ),
        (["reproduce", "nest"], "unknown experiment 'nest'"),
        (["reproduce", "--seeds", "0"], "--seeds must be a whole number from 1 to 1,000, got 0"),
        (["eval", "follow", "--policy", "nonsense", "--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_bad_input_gets_one_sentence_and_exit_2(capsys, argv, message):
    assert message in bad(capsys, *argv)


@pytest.mark.parametrize(
    "argv",
    [
        ["--features", "flock-v7"],
        ["--set", "features=flock-v7"],
        ["--features", "flock-v2", "--set", "features=flock-v7"],  # --set comes last
    ],
)
def test_a_learners_recipe_whether_features_is_a_flag_or_a_set(argv):
    """``--features`` and ``--set features=`` both start from the learner's recipe
    (as sweeps and boidlab.configure do); the other --set fields apply on top."""
    from dataclasses import replace

    from boidlab.cli.main import _task_config, build_parser
    from boidlab.tasks.flock import flock_v7_config
    from boidlab.tasks.registry import get_task

    args = build_parser().parse_args(["train", "flock", *argv, "--set", "crowd_size=64"])
    config = _task_config(
        args, get_task("flock"), features=args.features, episodes=args.episodes, steps=None
    )
    assert config == replace(flock_v7_config(), crowd_size=64)


def test_train_flock_help_names_every_learner_that_trains_under_noise(capsys, monkeypatch):
    """``train flock --help`` lists, under --noise, the feature sets noisy sensing
    computes (the list once went stale when flock-v7 learned to sense through noise)."""
    from boidlab.policies.noisy import PERCEIVED

    monkeypatch.setenv("COLUMNS", "10000")  # one line an option: argparse wraps at hyphens
    assert main(["train", "flock", "--help"]) == 0
    (noise,) = [line for line in capsys.readouterr().out.splitlines() if "  --noise" in line]
    assert all(name in noise for name in PERCEIVED)


def test_weights_that_are_not_json(tmp_path, capsys):
    w = tmp_path / "w.json"
    w.write_text("{not json")
    assert "is not valid JSON" in bad(capsys, "eval", "follow", "--weights", str(w))


def test_weights_for_another_feature_set(trained, capsys):
    err = bad(
        capsys,
        "eval",
        "follow",
        "--weights",
        str(trained / "weights.json"),
        "--features",
        "follow-v1",
    )
    assert "trained for feature set follow-v2, but this run uses follow-v1" in err


def test_weights_for_another_task(trained, tmp_path, capsys):
    data = json.loads((trained / "weights.json").read_text())
    data["features"] = "no-such-set"
    w = tmp_path / "w.json"
    w.write_text(json.dumps(data))
    assert "unknown feature set 'no-such-set'" in bad(capsys, "eval", "follow", "--weights", str(w))


def test_output_folder_that_cannot_be_written(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    err = bad(
        capsys, "train", "follow", "--episodes", "1", "--steps", "5", "--out", str(blocker / "sub")
    )
    assert "cannot write to output folder" in err
    err = bad(capsys, "reproduce", "--out", str(blocker))
    assert "exists and is not a folder" in err


def test_trajectory_must_be_npz_and_nothing_half_written(tmp_path, capsys):
    target = tmp_path / "run.txt"
    assert "--trajectory must name a .npz file" in bad(
        capsys, "eval", "follow", "--policy", "rules", "--steps", "5", "--trajectory", str(target)
    )
    assert list(tmp_path.iterdir()) == []


def test_the_installed_program_exits_2_without_a_traceback():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "boidlab",
            "eval",
            "follow",
            "--policy",
            "rules",
            "--crash-radius",
            "0",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("boidlab: error: world.crash_radius")
    assert "Traceback" not in proc.stderr


def test_a_trajectory_carries_its_provenance_and_replays_as_a_gif_that_keeps_the_flock(
    tmp_path, capsys
):
    from PIL import Image

    from boidlab.io.trajectory import load_provenance
    from boidlab.viz.plots import flock_zoom

    traj, gif = tmp_path / "run.npz", tmp_path / "run.gif"
    argv = ["eval", "flock", "--policy", "rules", "--size", "12", "--steps", "90"]
    assert main([*argv, "--seed", "3", "--trajectory", str(traj)]) == 0
    with np.load(traj) as data:
        made = load_provenance(data)
        positions = data["positions"]
    assert made["policy"] == "rules" and made["seed"] == 3 and made["experiment"] == "flock"
    assert made["boidlab_version"] and made["config"]["world"]["crash_radius"] == 30.0
    assert main(["replay", str(traj), "--record", str(gif), "--every", "9"]) == 0
    assert "10 frames" in capsys.readouterr().out
    with Image.open(gif) as image:
        assert image.size[0] >= 640 and image.n_frames == 10
    # the view follows the flock's centre at one zoom: nearly every bird stays in it
    half = flock_zoom(positions[::9])
    centre = np.median(positions[::9], axis=1, keepdims=True)
    inside = (np.abs(positions[::9] - centre) <= half).all(axis=-1)
    assert inside.mean() > 0.95
    direct = tmp_path / "direct.gif"  # eval renders its own run as well
    assert main([*argv, "--steps", "6", "--record", str(direct)]) == 0
    with Image.open(direct) as image:
        assert image.size[0] >= 640 and image.n_frames == 6
    assert main([*argv, "--record", str(tmp_path / "x.png")]) == 2
    assert main(["replay", str(tmp_path / "none.npz"), "--record", str(gif)]) == 2
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    assert main(["replay", str(tmp_path / "bad.npz"), "--record", str(gif)]) == 2
    assert "is not a boidlab trajectory" in capsys.readouterr().err
