"""The edges: bad numbers, broken files, full and read-only disks, killed processes.

Every case is a user's mistake or a fault of the machine, and each must end in one
sentence on stderr with exit code 2 (or a correct answer), no traceback, and no
partial or temporary file left behind.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from boidlab.cli.main import main

EVAL = ["eval", "follow", "--policy", "rules", "--steps", "10"]


def one_sentence(capsys, *argv, code=2):
    """Run the program; check the exit code and a single line on stderr; return it."""
    got = main(list(argv))
    err = capsys.readouterr().err
    assert got == code, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


def leftovers(folder):
    """Temporary files anywhere under ``folder``."""
    return [p for p in Path(folder).rglob("*") if ".tmp" in p.name]


# --- numbers at the boundary ------------------------------------------------------


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["eval", "flock", "--policy", "rules", "--leader-speed", "1e200", "--steps", "5"],
            "leader.speed must be a finite number",
        ),
        (
            ["eval", "flock", "--policy", "rules", "--leader-speed", "1e15", "--steps", "5"],
            "leader.speed must be a finite number of at most 1e+09",
        ),
        ([*EVAL, "--leader-speed", "1e300", "--json"], "leader.speed"),
        ([*EVAL, "--leader-speed", "nan"], "--leader-speed must be a finite number"),
        ([*EVAL, "--set", "world.max_speed=true"], "world.max_speed must be a number, got True"),
        ([*EVAL, "--set", "reward.crash=abc"], "reward.crash must be a number, got 'abc'"),
        ([*EVAL, "--set", "reward.crash=NaN"], "reward.crash must be a finite number"),
        ([*EVAL, "--set", "world.too_close_factor=abc"], "world.too_close_factor must be"),
        ([*EVAL, "--set", "leader.path=3"], "leader.path must be text, got 3"),
        ([*EVAL, "--seed", "-1"], "--seed must be a whole number from 0"),
        ([*EVAL, "--steps", "1000000000000"], "--steps must be a whole number from 1 to"),
        ([*EVAL, "--steps", str(10**23)], "--steps must be a whole number from 1 to"),
        (
            ["train", "follow", "--episodes", "2", "--steps", "20", "--set", "reward.crash=NaN"],
            "reward.crash must be a finite number",
        ),
        (["train", "follow", "--episodes", "2", "--eta0", "1e300"], "q.eta0 must be a finite"),
        (["train", "follow", "--seed", "-1"], "--seed must be a whole number from 0"),
        (["train", "follow", "--set", "episodes=2.5"], "follow.episodes must be a whole number"),
        (["reproduce", "--workers", "0"], "--workers must be a whole number from 1"),
        (["sweep", "x.toml", "--workers", "0"], "--workers must be a whole number from 1"),
        (["view", "flock", "--frames", str(10**9)], "--frames must be a whole number"),
    ],
)
def test_a_bad_number_is_one_sentence_before_anything_runs(
    capsys, tmp_path, monkeypatch, argv, message
):
    monkeypatch.chdir(tmp_path)  # a train that ran would write runs/ here
    assert message in one_sentence(capsys, *argv)
    assert not (tmp_path / "runs").exists()


def test_a_diverging_learner_stops_with_a_sentence_and_writes_nothing(capsys, tmp_path):
    out = tmp_path / "run"
    err = one_sentence(
        capsys, "train", "follow", "--episodes", "3", "--steps", "200", "--eta0", "1e9",
        "--out", str(out), "--quiet",
    )  # fmt: skip
    assert "training diverged in episode 1" in err and "q.eta0 = 1e+09" in err
    assert not out.exists()  # the folder it made, empty, is gone


def test_a_diverging_batch_names_the_seed():
    from boidlab.core.errors import TrainingDiverged
    from boidlab.policies.qlearning import QConfig
    from boidlab.tasks.follow import FollowConfig
    from boidlab.training.batch import train_follow_seeds

    config = FollowConfig.small(q=QConfig(eta0=1e9))
    with pytest.raises(TrainingDiverged, match="in episode 1 of seed 0"):
        train_follow_seeds(config, [0, 1])


def test_the_api_takes_no_non_finite_setting():
    from boidlab.core.errors import ConfigError
    from boidlab.core.world import WorldConfig
    from boidlab.rewards.follow import FollowReward

    with pytest.raises(ConfigError, match=r"reward\.crash must be a finite number"):
        FollowReward(crash=float("nan"))
    with pytest.raises(ConfigError, match=r"world\.max_speed must be a number, got True"):
        WorldConfig(max_speed=True)


def test_a_seed_below_zero_is_a_boidlab_error():
    from boidlab.core.errors import BoidlabError
    from boidlab.sim.seeding import Purpose, episode_streams

    with pytest.raises(BoidlabError, match="a seed must be a whole number of at least 0"):
        episode_streams(-1, Purpose.EVAL, 1)


# --- the compiled kernels never crash ----------------------------------------------

CRASH = textwrap.dedent(
    """
    import sys
    import numpy as np
    from boidlab.core.world import WorldConfig, make_state
    from boidlab.features import get_feature_set
    from boidlab.features.base import Snapshot
    from boidlab.policies.flock_rules import FlockRulesPolicy
    from boidlab.policies.qlearning import LinearQPolicy

    for value in sys.argv[1:]:
        print("trying", value, flush=True)  # the last one tried is the one that crashed
        rng = np.random.default_rng(0)
        pos = rng.uniform(0, 500, (16, 2))
        pos[3] = (float(value), float(value))
        state = make_state(pos, rng.uniform(0, 360, 16), np.full(16, 2.0), [0] + [3] * 15)
        FlockRulesPolicy().step(state, WorldConfig())
        snap = Snapshot.of(state, WorldConfig())
        for name in ("flock-v1", "flock-v2"):
            get_feature_set(name)(snap, np.arange(1, 16))
        LinearQPolicy(get_feature_set("flock-v1"), [-38.0, -28.0, -5.0, 1.0]).act(
            snap, np.arange(1, 16), rng
        )
        print("answered", value, flush=True)
    """
)


def test_one_bird_far_off_or_not_a_number_gets_an_answer_not_a_crash():
    """A bird at 1e300 once made the Reynolds kernel write off its grid (a segmentation
    fault), a NaN a bus error; in a process of their own (one for all five values, one
    after another), so a crash fails the test and its output names the value."""
    values = ["1e300", "nan", "inf", "-1e308", "1e15"]
    done = subprocess.run(
        [sys.executable, "-c", CRASH, *values], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stdout[-300:] + done.stderr[-2000:]
    assert done.stdout.split() == [w for v in values for w in ("trying", v, "answered", v)]


def test_the_kernels_answer_any_input_hypothesis():
    """Random finite, huge and non-finite positions and headings through the public
    API: the compiled Reynolds step and the flock features answer (or raise a Python
    error), never crash the process."""
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from boidlab.core.world import WorldConfig, make_state
    from boidlab.features import get_feature_set
    from boidlab.features.base import Snapshot
    from boidlab.policies.flock_rules import FlockRulesPolicy
    from boidlab.policies.qlearning import LinearQPolicy

    coordinate = st.one_of(
        st.floats(-1e3, 1e3),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([1e300, -1e300, 1e308, -1e308, 0.0]),
    )
    world = WorldConfig()
    sets = [get_feature_set(name) for name in ("flock-v1", "flock-v2")]
    learner = LinearQPolicy(sets[0], [-38.0, -28.0, -5.0, 1.0])
    rng = np.random.default_rng(0)

    @settings(max_examples=60, deadline=None, derandomize=True)
    @given(
        st.integers(2, 12).flatmap(
            lambda n: st.tuples(
                st.lists(st.tuples(coordinate, coordinate), min_size=n, max_size=n),
                st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=n, max_size=n),
            )
        )
    )
    def check(data):
        points, headings = data
        n = len(points)
        state = make_state(points, headings, np.full(n, 2.0), [0] + [3] * (n - 1))
        FlockRulesPolicy().step(state, world)
        snapshot = Snapshot.of(state, world)
        for fs in sets:
            fs(snapshot, np.arange(1, n))
        learner.act(snapshot, np.arange(1, n), rng)

    assert hypothesis is not None
    check()


# --- files ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    out = tmp_path_factory.mktemp("w")
    argv = ["train", "follow", "--episodes", "1", "--steps", "20", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    return json.loads((out / "weights.json").read_text())


@pytest.mark.parametrize(
    "change, message",
    [
        ({"format_version": 99}, "is format version 99, from a newer boidlab"),
        ({"format_version": "one"}, "format_version that is not a version"),
        ({"n_updates": "many"}, "n_updates must be a whole number of at least 0, got 'many'"),
        ({"n_updates": None}, "n_updates must be a whole number"),
        ({"config": [1, 2]}, "config must be a mapping"),
    ],
)
def test_a_damaged_weights_file_is_one_sentence(capsys, tmp_path, weights, change, message):
    path = tmp_path / "w.json"
    path.write_text(json.dumps({**weights, **change}))
    assert message in one_sentence(capsys, "eval", "follow", "--weights", str(path))


@pytest.fixture(scope="module")
def flock_weights(tmp_path_factory):
    out = tmp_path_factory.mktemp("fw")
    argv = ["train", "flock", "--episodes", "1", "--steps", "20", "--set", "crowd_episodes=0"]
    argv += ["--set", "follow.episodes=1", "--set", "follow.steps=20", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    return out


def test_a_non_finite_follower_inside_flock_weights_is_refused(capsys, tmp_path, flock_weights):
    data = json.loads((flock_weights / "weights.json").read_text())
    name = next(iter(data["config"]["follower"]["weights"]))
    data["config"]["follower"]["weights"][name] = float("nan")
    path = tmp_path / "w.json"
    path.write_text(json.dumps(data))
    argv = ["eval", "flock", "--weights", str(path), "--size", "3", "--steps", "5"]
    assert "not finite" in one_sentence(capsys, *argv)


def test_a_broken_follower_file_is_refused_at_every_size(capsys, tmp_path, flock_weights):
    broken = tmp_path / "follower.json"
    broken.write_text("{")
    argv = ["eval", "flock", "--weights", str(flock_weights / "weights.json"), "--steps", "5"]
    argv += ["--follower-weights", str(broken), "--size", "16"]
    assert "is not valid JSON" in one_sentence(capsys, *argv)


@pytest.mark.parametrize(
    "header, message",
    [("cell_size: 1e-300", "cell_size must be a number from 0.01"), ("cell_size: 1e300", "1e+06")],
)
def test_a_maze_cell_size_out_of_range_is_refused(capsys, tmp_path, header, message):
    maze = tmp_path / "m.txt"
    maze.write_text(f"{header}\n#####\n#S.G#\n#####\n")
    assert message in one_sentence(capsys, "maze", "check", str(maze))


def test_a_maze_too_big_to_plan_is_refused_at_once(capsys, tmp_path):
    maze = tmp_path / "m.txt"
    row = "." * 5000
    maze.write_text("S" + row[1:] + "\n" + (row + "\n") * 4998 + row[:-1] + "G\n")
    start = time.perf_counter()
    assert "a maze may have at most 1,000,000 cells" in one_sentence(
        capsys, "maze", "check", str(maze)
    )
    assert time.perf_counter() - start < 20  # read and refused, not planned (a loose bound)


@pytest.mark.parametrize(
    "argv",
    [
        [*EVAL, "--trajectory", "{dir}/t.npz"],
        ["view", "flock", "--policy", "rules", "--headless", "--record", "{dir}/r.gif"],
    ],
    ids=["trajectory", "record"],
)
def test_an_output_that_is_a_folder_is_one_sentence(capsys, tmp_path, argv):
    folder = tmp_path / ("t.npz" if "--trajectory" in argv else "r.gif")
    folder.mkdir()
    argv = [a.replace("{dir}", str(tmp_path)) for a in argv]
    assert "is a folder" in one_sentence(capsys, *argv)


def test_bench_json_at_a_folder_is_refused_before_timing(capsys, tmp_path):
    from boidlab.bench import main as bench

    assert bench(["--sizes", "16", "--json", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_without_a_display_view_says_to_record_instead(capsys, monkeypatch):
    pytest.importorskip("pygame")
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(name, raising=False)
    if not sys.platform.startswith("linux"):
        pytest.skip("the display check is for Linux")
    assert "--headless --record" in one_sentence(capsys, "view", "flock", "--policy", "rules")


# --- full and read-only disks -------------------------------------------------------


@pytest.fixture
def tiny_disk(tmp_path):
    """A 1 MB file system, full but for a few kilobytes; skipped where none can be
    mounted (mounting needs root)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)], capture_output=True
    )
    if made.returncode != 0:
        pytest.skip("cannot mount a small file system here (needs root)")
    try:
        (mount / "filler").write_bytes(b"\0" * (1024 * 1024 - 12 * 1024))
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def _runs_into(disk, *argv):
    return [a.replace("{disk}", str(disk)) for a in argv]


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", "follow", "--policy", "rules", "--steps", "2000", "--trajectory", "{disk}/t.npz"],
        ["train", "follow", "--episodes", "1", "--steps", "20", "--out", "{disk}/run", "--quiet"],
        ["sweep", "{sweep}", "--out", "{disk}/sweep", "--workers", "1", "--quiet"],
        ["reproduce", "follow", "--seeds", "1", "--protocol", "boidlab", "--workers", "1"],
    ],
    ids=["eval --trajectory", "train", "sweep", "reproduce"],
)
def test_a_full_disk_is_one_sentence_and_no_partial_file(
    capsys, tmp_path, tiny_disk, tiny_follow_reproduction, argv
):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    argv = [a.replace("{sweep}", str(sweep)) for a in _runs_into(tiny_disk, *argv)]
    if argv[0] == "reproduce":
        argv += ["--out", f"{tiny_disk}/rep", "--quiet"]
    err = one_sentence(capsys, *argv)
    assert "No space left on device" in err and str(tiny_disk) in err
    assert leftovers(tiny_disk) == []
    assert not (tiny_disk / "run" / "learning_curve.csv").exists()
    assert not list(tiny_disk.rglob(".boidlab.lock"))


def test_a_failed_train_removes_the_files_it_wrote_whatever_their_time_stamps(
    capsys, tmp_path, monkeypatch
):
    """The files a failed training wrote go even where the file system stamped them
    before the run began (tmpfs keeps a coarse clock), and an older run's file that it
    did not touch stays even where its stamp is later than the run's start."""
    import errno
    import os
    import time

    import boidlab.cli.main as cli

    out = tmp_path / "run"
    out.mkdir()
    older = out / "model.json"
    older.write_text("an older run's")
    os.utime(older, (time.time() + 3600,) * 2)
    write_curve = cli._write_curve

    def curve_then_a_full_disk(folder, rewards, td):
        write_curve(folder, rewards, td)
        for name in ("learning_curve.csv", "learning_curve.png"):
            os.utime(folder / name, (time.time() - 3600,) * 2)
        raise OSError(errno.ENOSPC, "No space left on device", str(folder))

    monkeypatch.setattr(cli, "_write_curve", curve_then_a_full_disk)
    argv = ["train", "follow", "--episodes", "1", "--steps", "20", "--out", str(out)]
    err = one_sentence(capsys, *argv, "--quiet")
    assert "No space left on device" in err
    assert not (out / "learning_curve.csv").exists()
    assert not (out / "learning_curve.png").exists()
    assert older.read_text() == "an older run's"


def test_a_read_only_disk_and_a_file_in_the_way_are_one_sentence(capsys, tmp_path, tiny_disk):
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP)
    (tiny_disk / "filler").unlink()
    (tiny_disk / "a-file").write_text("x")
    err = one_sentence(capsys, "sweep", str(sweep), "--out", str(tiny_disk / "a-file"))
    assert "exists and is not a folder" in err
    subprocess.run(["mount", "-o", "remount,ro", str(tiny_disk)], check=True)
    err = one_sentence(capsys, "sweep", str(sweep), "--out", str(tiny_disk / "out"))
    assert "Read-only file system" in err


def test_copying_the_sweep_file_is_atomic(tmp_path, monkeypatch):
    import shutil

    from boidlab.core.errors import BoidlabError
    from boidlab.io.atomic import copy_file

    (tmp_path / "copy.toml").write_text("the old copy")

    def cut_short(src, dst):
        Path(dst).write_text("half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(shutil, "copyfile", cut_short)
    with pytest.raises(BoidlabError, match="No space left on device"):
        copy_file(tmp_path / "s.toml", tmp_path / "copy.toml")
    assert (tmp_path / "copy.toml").read_text() == "the old copy"
    assert leftovers(tmp_path) == []


# --- one writer per folder ------------------------------------------------------------


def test_a_second_run_into_a_claimed_folder_is_refused(capsys, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".boidlab.lock").write_text(
            json.dumps({"pid": holder.pid, "host": os.uname().nodename})
        )
        argv = ["train", "follow", "--episodes", "1", "--steps", "20", "--out", str(out)]
        err = one_sentence(capsys, *argv)
        assert f"in use by another boidlab run (process {holder.pid})" in err
    finally:
        holder.kill()
        holder.wait()


def test_a_stale_lock_and_orphaned_temporaries_are_cleared(capsys, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / ".boidlab.lock").write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    orphan = out / ".learning_curve.png.k2j4h5g6.tmp.png"  # what a kill -9 left
    orphan.write_bytes(b"half a picture")
    argv = ["train", "follow", "--episodes", "1", "--steps", "20", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    assert (out / "weights.json").exists()
    assert not orphan.exists() and not (out / ".boidlab.lock").exists()


# --- sweeps --------------------------------------------------------------------------

SWEEP = """
experiment = "follow"
seeds = 1
eval_steps = 30
[settings]
episodes = 1
steps = 20
[grid]
policy = ["rules", "random"]
"""


def test_a_billion_seeds_is_refused_at_once(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP.replace("seeds = 1", "seeds = 1000000000"))
    err = one_sentence(capsys, "sweep", str(path), "--out", str(tmp_path / "o"))
    assert "seeds must be from 1 to 1,000, got 1000000000" in err


def test_a_grid_of_a_million_points_is_refused_at_once(capsys, tmp_path):
    values = list(range(1, 1001))
    grid = f"[grid]\nsteps = {values}\nepisodes = {values}\n"
    path = tmp_path / "s.toml"
    path.write_text(SWEEP.split("[settings]")[0] + grid)
    start = time.perf_counter()
    err = one_sentence(capsys, "sweep", str(path), "--out", str(tmp_path / "o"))
    assert "1,000,000 trials" in err and "at most 100,000 trials" in err
    assert time.perf_counter() - start < 10


def test_a_damaged_trial_file_is_reported_and_run_again(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    out = tmp_path / "o"
    argv = ["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    trial = sorted((out / "trials").glob("*.json"))[0]
    trial.write_text("{}")
    assert main(argv) == 0
    assert "is damaged; running that trial again" in capsys.readouterr().err
    assert json.loads(trial.read_text())["status"] == "ok"


# --- processes ------------------------------------------------------------------------

LONG_SWEEP = """
experiment = "flock"
seeds = 4
eval_steps = 40000
[settings]
policy = "rules"
[grid]
size = [64, 65]
"""


def _alive_where(field, value):
    """Live processes whose field ``field`` of /proc/PID/stat after the name (1: the
    parent, 3: the session) is ``value`` (Linux's /proc)."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[field]) == value and fields[0] != "Z":
            alive.append(int(entry.name))
    return alive


def _session(sid):
    """Processes of session ``sid`` still alive."""
    return _alive_where(3, sid)


def _children(pid):
    """The live processes whose parent is ``pid``."""
    return _alive_where(1, pid)


def _start_sweep(tmp_path):
    spec = tmp_path / "long.toml"
    spec.write_text(LONG_SWEEP)
    argv = [sys.executable, "-m", "boidlab.cli.main", "sweep", str(spec), "--workers", "2"]
    argv += ["--out", str(tmp_path / "o"), "--quiet"]
    proc = subprocess.Popen(argv, start_new_session=True, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(_working(proc.pid)) < 3:  # server and workers
        time.sleep(0.2)
    assert len(_working(proc.pid)) >= 3, "the sweep's workers did not start"
    return proc


def _working(sid, seconds=0.3):
    """Processes of session ``sid`` but its leader that have run ``seconds`` of CPU time:
    a worker past its start (one stopped while the pool still forks it is another case:
    multiprocessing's server prints the failed start)."""
    busy = []
    for pid in _session(sid):
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        ticks = int(fields[11]) + int(fields[12])  # utime + stime
        if pid != sid and ticks >= seconds * os.sysconf("SC_CLK_TCK"):
            busy.append(pid)
    return busy


def _gone(sid, seconds=15):
    deadline = time.time() + seconds
    while time.time() < deadline:
        if not _session(sid):
            return True
        time.sleep(0.2)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_the_driver_with_sigkill_leaves_no_process(tmp_path):
    proc = _start_sweep(tmp_path)
    try:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        assert _gone(proc.pid), f"left alive: {_session(proc.pid)}"
    finally:
        for pid in _session(proc.pid):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sigterm_stops_a_sweep_as_ctrl_c_does(tmp_path):
    proc = _start_sweep(tmp_path)
    try:
        os.kill(proc.pid, signal.SIGTERM)
        asked = time.monotonic()
        _, err = proc.communicate(timeout=60)
        # Each trial runs for about a minute: the driver stops its workers, not waits.
        assert time.monotonic() - asked < 20.0
        assert proc.returncode == 143
        assert "Traceback" not in err
        assert "run the same command with --out" in err
        assert len(err.strip().splitlines()) == 1, err
        assert _gone(proc.pid), f"left alive: {_session(proc.pid)}"
    finally:
        for pid in _session(proc.pid):
            os.kill(pid, signal.SIGKILL)


# --- statistics -----------------------------------------------------------------------


def test_one_seed_has_no_interval_and_no_winner():
    from boidlab.metrics.stats import format_summary, reproduces, summarize, verdict

    one = summarize([3.0])
    assert format_summary(one, ".1f") == "3.0"
    assert verdict(one, summarize([1.0]), higher_is_better=True) == "few"
    assert reproduces(one, 3.0) == "-"


def _busy_then_report():
    """In a worker: run the compiled Reynolds step (its thread pool starts), then say
    which process this is and how many threads its kernels take."""
    import numba

    from boidlab.core.world import WorldConfig, make_state
    from boidlab.policies.flock_rules import FlockRulesPolicy

    rng = np.random.default_rng(0)
    n = 2048
    state = make_state(
        rng.uniform(0, 2000, (n, 2)), rng.uniform(0, 360, n), np.full(n, 2.0), [0] + [3] * (n - 1)
    )
    for _ in range(20):
        state = FlockRulesPolicy().step(state, WorldConfig())
    return os.getpid(), numba.get_num_threads()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_jobs_stopped_by_an_interrupt_end_their_workers_at_once(tmp_path):
    from boidlab.training.parallel import run_jobs

    def interrupt(*_):
        raise KeyboardInterrupt

    asked = []

    def press_ctrl_c_once_both_run():  # as a terminal's Ctrl-C would, in the main thread
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("*.running"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        asked.append(time.monotonic())
        signal.pthread_kill(threading.main_thread().ident, signal.SIGALRM)

    previous = signal.signal(signal.SIGALRM, interrupt)
    threading.Thread(target=press_ctrl_c_once_both_run, daemon=True).start()
    try:
        with pytest.raises(KeyboardInterrupt):
            jobs = [(tmp_path / f"{k}.running", 60.0) for k in range(3)]
            run_jobs(_mark_and_sleep, jobs, workers=2, progress=False)
    finally:
        signal.signal(signal.SIGALRM, previous)
    assert time.monotonic() - asked[0] < 15.0  # not the minute its jobs would run
    workers = [p for child in _children(os.getpid()) for p in _children(child)]
    assert not workers, f"workers left: {workers}"  # the pool's server forks them


def _mark_and_sleep(marker, seconds):
    """In a worker: say this job runs (a file at ``marker``), then sleep ``seconds``."""
    marker.touch()
    time.sleep(seconds)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_take_one_thread_each_and_an_idle_pool_does_not_spin():
    from boidlab.training.parallel import default_workers, process_pool

    def cpu_seconds(pid):
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    with process_pool(64) as pool:
        assert pool._max_workers == default_workers()  # never more processes than cores
        answers = [pool.submit(_busy_then_report).result() for _ in range(2)]
        assert all(threads == 1 for _, threads in answers)
        pids = {pid for pid, _ in answers}
        before = {pid: cpu_seconds(pid) for pid in pids}
        time.sleep(2.0)
        spent = sum(cpu_seconds(pid) - before[pid] for pid in pids)
    assert spent < 0.2, f"idle workers used {spent:.2f} CPU seconds in 2 s"


def test_lists_where_a_configuration_has_tuples_are_taken(capsys):
    """JSON and --set give lists: the classes that hold tuples turn them into tuples
    before the fields are checked."""
    from boidlab.policies.deep import DQNConfig

    assert DQNConfig(hidden=[32, 16]).hidden == (32, 16)
    argv = ["eval", "split", "--policy", "rules", "--steps", "5"]
    assert main([*argv, "--set", "course.obstacles=[[900, 400, 60]]"]) == 0
    capsys.readouterr()
