"""``boidlab reproduce`` and the experiments that need an extra (deep needs PyTorch)."""

import json

from boidlab.cli.main import main
from boidlab.reports import reproduce as rp


def fake(name):
    def run(out, seeds, **_kwargs):
        out.mkdir(parents=True, exist_ok=True)
        return {"experiment": name, "seeds": seeds}, f"## {name} section\n"

    return run


def without_torch(monkeypatch):
    monkeypatch.setattr(rp, "EXPERIMENTS", {"follow": fake("follow"), "deep": fake("deep")})
    monkeypatch.setattr(rp, "OPTIONAL", {"deep": lambda: "PyTorch is not installed: pip it"})


def test_reproduce_everything_skips_what_cannot_run_and_says_why(tmp_path, monkeypatch):
    without_torch(monkeypatch)
    top = rp.reproduce([], tmp_path / "run", seeds=1, progress=False)
    assert top["experiment"] == "follow" and top["skipped"] == {
        "deep": "PyTorch is not installed: pip it"
    }
    report = (tmp_path / "run" / "report.md").read_text()
    assert "Skipped `deep`: PyTorch is not installed: pip it." in report
    assert "## follow section" in report and "## deep section" not in report
    assert json.loads((tmp_path / "run" / "results.json").read_text())["skipped"]


def test_reproduce_deep_by_name_without_its_extra_is_one_clear_error(tmp_path, monkeypatch, capsys):
    without_torch(monkeypatch)
    code = main(["reproduce", "deep", "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "boidlab reproduce deep cannot run: PyTorch is not installed" in err
    assert "Traceback" not in err and not (tmp_path / "run" / "report.md").exists()


def test_reproduce_runs_the_optional_experiment_when_its_extra_is_there(tmp_path, monkeypatch):
    monkeypatch.setattr(rp, "EXPERIMENTS", {"follow": fake("follow"), "deep": fake("deep")})
    monkeypatch.setattr(rp, "OPTIONAL", {"deep": lambda: None})
    top = rp.reproduce([], tmp_path / "run", seeds=1, progress=False)
    assert set(top["experiments"]) == {"follow", "deep"} and "skipped" not in top


def test_the_report_page_shows_figures_side_by_side_and_the_cache_goes(tmp_path, monkeypatch):
    """The split section puts two GIFs on one line; the page must come out (it once
    looped for ever there), and the training cache of the run must not stay behind."""
    from boidlab.io.memo import ENV

    def split(out, seeds, **_kwargs):
        import os

        out.mkdir(parents=True, exist_ok=True)
        assert ENV in os.environ  # the experiments share their trainings through it
        return {"experiment": "split"}, "## split\n\n![a](split/a.gif) ![b](split/b.gif)\n"

    monkeypatch.setattr(rp, "EXPERIMENTS", {"split": split})
    monkeypatch.setattr(rp, "OPTIONAL", {})
    rp.reproduce([], tmp_path / "run", seeds=1, progress=False)
    page = (tmp_path / "run" / "report.html").read_text()
    assert "missing figure: split/a.gif" in page and "missing figure: split/b.gif" in page
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == [
        "report.html",
        "report.md",
        "results.json",
        "split",
    ]


def test_the_command_names_what_it_skipped_and_ends_with_the_page_to_open(
    tmp_path, monkeypatch, capsys
):
    without_torch(monkeypatch)
    out = tmp_path / "run"
    assert main(["reproduce", "--seeds", "1", "--out", str(out), "--quiet"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "skipped deep: PyTorch is not installed: pip it" in lines
    assert lines[-1] == f"open {out / 'report.html'}"
