"""The committed run: docs/results.md and the README's headline are made from
docs/results.json, and docs/paper.md names every setting of the authors' protocol."""

import json
from dataclasses import fields
from pathlib import Path

from boidlab.authors.protocol import AuthorsProtocol
from boidlab.reports.published import END, START, headline_table, results_page

ROOT = Path(__file__).resolve().parents[1]


def committed():
    return json.loads((ROOT / "docs" / "results.json").read_text(encoding="utf-8"))


def test_the_readme_headline_is_made_from_the_committed_run():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split(START, 1)[1].split(END, 1)[0].strip()
    assert block == headline_table(committed())


def test_docs_results_is_the_committed_runs_report():
    page = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    assert page == results_page(committed())


def test_the_committed_run_has_both_protocols_and_its_provenance():
    top = committed()
    run = top["run"]
    assert run["protocols"] == ["boidlab", "authors"] and not run["full"]
    for name in ("follow", "flock", "maze"):
        result = top["experiments"][name]
        assert "authors" in result and "authors_definitions" in result
        assert len(result["seeds"]) >= 3


def test_docs_paper_names_every_setting_of_the_authors_protocol():
    text = (ROOT / "docs" / "paper.md").read_text(encoding="utf-8")
    missing = [f.name for f in fields(AuthorsProtocol) if f"`{f.name}`" not in text]
    assert not missing


def test_nothing_users_read_points_outside_the_repository():
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        assert "../shared" not in path.read_text(encoding="utf-8"), path
        assert "NOTES.md" not in path.read_text(encoding="utf-8"), path
    for path in sorted((ROOT / "src" / "boidlab").rglob("*.py")):
        assert "NOTES.md" not in path.read_text(encoding="utf-8"), path


def test_the_readme_is_a_front_door():
    assert len((ROOT / "README.md").read_bytes()) <= 15 * 1024
