"""report.html: the Markdown report as one self-contained page (figures inlined)."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".svg": "image/svg+xml"}
STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1150px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.86em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.5em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #f2f2ee; }
code { background: #f4f4f0; padding: 0 0.2em; border-radius: 3px; }
img { max-width: 100%; margin: 0.5em 0; }
h1, h2, h3 { line-height: 1.2; }
"""


def _inline(text: str) -> str:
    """Escape ``text`` and turn `code` spans into <code>."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) > 1:
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
        else:
            out.append(html.escape(part))
    return "".join(out)


IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)]+)\)")
IMAGES_LINE = re.compile(r"^(?:!\[[^\]]*\]\([^)]+\)\s*)+$")
"""A line of nothing but images (side by side when there are several)."""


def _image(alt: str, src: str, base: Path) -> str:
    path = base / src
    mime = MIME.get(path.suffix.lower())
    if mime is None or not path.is_file():
        return f"<em>missing figure: {html.escape(src)}</em>"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'


def markdown_to_html(markdown: str, base: Path, title: str = "boidlab report") -> str:
    """The subset of Markdown boidlab's reports use: headings, paragraphs, tables, images."""
    body: list[str] = []
    lines = markdown.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        heading = re.match(r"^(#{1,6}) (.*)$", line)
        if heading:
            level = len(heading.group(1))
            body.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
            i += 1
        elif IMAGES_LINE.match(line.strip()):
            figures = " ".join(_image(alt, src, base) for alt, src in IMAGE.findall(line))
            body.append(f"<p>{figures}</p>")
            i += 1
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, rest = rows[0], [r for r in rows[1:] if not all(set(c) <= {"-", ":"} for c in r)]
            out = ["<table><thead><tr>"]
            out += [f"<th>{_inline(c)}</th>" for c in head]
            out.append("</tr></thead><tbody>")
            for r in rest:
                out.append("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>")
            out.append("</tbody></table>")
            body.append("".join(out))
        else:
            para = [line.strip()]  # whatever it starts with, a paragraph takes this line
            i += 1
            while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||!\[)", lines[i]):
                para.append(lines[i].strip())
                i += 1
            body.append(f"<p>{_inline(' '.join(para))}</p>")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head>\n<body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )
