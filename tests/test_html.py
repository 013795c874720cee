"""report.html from the Markdown report: every kind of line, and lines that look like one
kind but are another (which once sent the converter round in circles)."""

import base64

from boidlab.reports.html import markdown_to_html

PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg=="
)


def test_headings_tables_code_and_figures(tmp_path):
    (tmp_path / "a.png").write_bytes(PNG)
    page = markdown_to_html(
        "# Title\n\nSome `code` & text\non two lines.\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n"
        "![a figure](a.png)\n",
        tmp_path,
    )
    assert "<h1>Title</h1>" in page
    assert "<p>Some <code>code</code> &amp; text on two lines.</p>" in page
    assert "<th>a</th><th>b</th>" in page and "<td>1</td><td>2</td>" in page
    assert page.count('<img alt="a figure" src="data:image/png;base64,') == 1


def test_figures_side_by_side_on_one_line(tmp_path):
    (tmp_path / "a.png").write_bytes(PNG)
    page = markdown_to_html("![left](a.png) ![right](gone.gif)\n", tmp_path)
    assert '<img alt="left"' in page and "missing figure: gone.gif" in page


def test_lines_that_only_look_like_headings_or_figures_are_paragraphs(tmp_path):
    page = markdown_to_html(
        "#nospace\n![not closed](x.png\n![a](x.png) and then words\n|\nplain\n", tmp_path
    )
    assert "<p>#nospace</p>" in page
    assert "![not closed](x.png" in page and "and then words" in page
    assert "plain" in page


def test_every_flock_a_report_draws_has_a_colour_of_its_own():
    """Each report's figures name their flocks by its labels: every label has a fixed
    colour, and no two of one report's labels share one."""
    import boidlab.reports.flock as flock
    import boidlab.reports.noise as noise
    import boidlab.reports.split as split
    from boidlab.viz.plots import POLICY_COLOURS

    for labels in (flock.LABELS, flock.CURVE_LABELS, noise.LABELS, split.LABELS):
        names = list(labels.values())
        assert all(name in POLICY_COLOURS for name in names), names
        colours = [POLICY_COLOURS[name] for name in names]
        assert len(set(colours)) == len(colours), names
