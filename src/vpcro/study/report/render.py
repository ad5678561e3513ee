"""The report's blocks rendered as Markdown (``report.md``) and as one self-contained HTML page
(``report.html``): the same document, every figure by file name in the one and embedded as a
base64 data URI in the other, so the page loads nothing from anywhere else and opens offline."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..results import StudyResult
from . import prose
from .blocks import Block, Bullets, Figure, Heading, Missing, Note, Paragraph, Table
from .document import build_document

__all__ = ["html_page", "markdown", "render_html", "render_markdown"]

# --- Markdown

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|])")
_ENTITY_LIKE = re.compile(r"&(?=#?[A-Za-z0-9]+;)")


def _md_text(text: Any, *, line: bool = False) -> str:
    """Text for Markdown: no ``<`` left to start a tag, nothing that reads as an entity, the
    inline Markdown punctuation backslash-escaped, and no line break; with ``line`` (text that
    starts a line) nothing at its start that would make it a heading, quote or list."""
    out = _ENTITY_LIKE.sub("&amp;", " ".join(str(text).split()))
    out = _MD_SPECIAL.sub(r"\\\1", out.replace("<", "&lt;"))
    if line:
        out = re.sub(r"^([#>+-])", r"\\\1", out)
        out = re.sub(r"^([0-9]+)([.)])(?=\s|$)", r"\1\\\2", out)
    return out


def markdown(blocks: Sequence[Block], figures: Mapping[str, Path]) -> str:
    """Blocks as Markdown.

    Parameters
    ----------
    blocks : sequence of Block
    figures : mapping of str to Path
        Figure name -> its file; each image is referred to by file name, so the Markdown
        belongs in the figures' folder.

    Returns
    -------
    str
    """
    lines: list[str] = []
    fig_no = 0
    for block in blocks:
        match block:
            case Heading(level, text):
                lines += ["#" * level + " " + _md_text(text), ""]
            case Paragraph(text):
                lines += [_md_text(text, line=True), ""]
            case Note(text):
                lines += ["> **" + _md_text(text) + "**", ""]
            case Missing(text):
                lines += ["> " + _md_text(text), ""]
            case Bullets(items):
                lines += ["- " + _md_text(item) for item in items] + [""]
            case Table(headers, rows):
                lines.append("| " + " | ".join(_md_text(h) for h in headers) + " |")
                lines.append("|" + "|".join("---" for _ in headers) + "|")
                lines += ["| " + " | ".join(_md_text(c) for c in row) + " |" for row in rows]
                lines.append("")
            case Figure(name, caption):
                path = figures.get(name)
                if path is None:
                    lines += ["> " + prose.FIGURE_NOT_DRAWN.format(name=_md_text(name)), ""]
                    continue
                fig_no += 1
                lines += [f"![{_md_text(caption)}]({Path(path).name})", "",
                          f"*Figure {fig_no}. {_md_text(caption)}*", ""]
    return "\n".join(lines).rstrip() + "\n"


def render_markdown(result: StudyResult, figures: Mapping[str, Path]) -> str:
    """The report as Markdown (``report.md``).

    Parameters
    ----------
    result : StudyResult
        The study.
    figures : mapping of str to Path
        What ``write_figures`` drew; the report belongs in the figures' folder.

    Returns
    -------
    str
    """
    return markdown(build_document(result), figures)


# --- HTML

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       max-width: 72rem; margin: 2rem auto; padding: 0 1rem; color: #1d1d1d; line-height: 1.45; }
h1 { font-size: 1.7rem; } h2 { margin-top: 2.2rem; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.55rem; text-align: left; vertical-align: top; }
th { background: #f3f3f3; }
td:not(:first-child) { font-variant-numeric: tabular-nums; }
figure { margin: 1.2rem 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #e3e3e3; }
figcaption { font-size: 0.9rem; color: #444; margin-top: 0.3rem; }
.note { background: #fff4d6; border-left: 4px solid #f0a202; padding: 0.5rem 0.8rem;
        font-weight: 600; }
.missing { background: #f3f3f3; border-left: 4px solid #999; padding: 0.5rem 0.8rem; }
p, li, td, th, figcaption, h1, h2, h3 { overflow-wrap: anywhere; }
@media (max-width: 40rem) {
  body { margin: 1rem auto; padding: 0 0.75rem; }
  h1 { font-size: 1.35rem; } h2 { font-size: 1.25rem; }
  table, tbody, tr, td { display: block; }
  table { border: none; font-size: 0.88rem; }
  thead { position: absolute; width: 1px; height: 1px; overflow: hidden;
          clip-path: inset(50%); white-space: nowrap; }
  tr { border: 1px solid #ccc; margin: 0 0 0.6rem; }
  td { border: none; border-top: 1px solid #eee; display: flex; gap: 0.6rem; }
  td::before { content: attr(data-label); flex: 0 0 42%; color: #555; }
  td:first-child { border-top: none; background: #f3f3f3; font-weight: 600; }
  td:first-child::before { content: none; }
}
""".strip()

_UNTITLED = "VPCRO study"


def _h(text: Any) -> str:
    return html.escape(str(text), quote=True)


def html_page(blocks: Sequence[Block], figures: Mapping[str, Path]) -> str:
    """Blocks as one HTML page, titled by the first heading.

    Parameters
    ----------
    blocks : sequence of Block
    figures : mapping of str to Path
        Figure name -> its PNG file, embedded as a data URI.

    Returns
    -------
    str
        No scripts, and nothing loaded from elsewhere.
    """
    title = blocks[0].text if blocks and isinstance(blocks[0], Heading) else _UNTITLED
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{_h(title)}</title>", f"<style>\n{_CSS}\n</style>", "</head>", "<body>"]
    fig_no = 0
    for block in blocks:
        match block:
            case Heading(level, text):
                parts.append(f"<h{level}>{_h(text)}</h{level}>")
            case Paragraph(text):
                parts.append(f"<p>{_h(text)}</p>")
            case Note(text):
                parts.append(f'<p class="note">{_h(text)}</p>')
            case Missing(text):
                parts.append(f'<p class="missing">{_h(text)}</p>')
            case Bullets(items):
                parts.append("<ul>" + "".join(f"<li>{_h(i)}</li>" for i in items) + "</ul>")
            case Table(headers, rows):
                # Each cell names its column, which a narrow screen shows beside it: there a
                # row is a card of its cells, one under another, instead of a line too wide.
                parts.append("<table><thead><tr>" + "".join(f"<th>{_h(x)}</th>" for x in headers)
                             + "</tr></thead><tbody>"
                             + "".join("<tr>" + "".join(f'<td data-label="{_h(h)}">{_h(c)}</td>'
                                                        for h, c in zip(headers, row))
                                       + "</tr>" for row in rows)
                             + "</tbody></table>")
            case Figure(name, caption):
                path = figures.get(name)
                if path is None:
                    parts.append('<p class="missing">'
                                 + prose.FIGURE_NOT_DRAWN.format(name=_h(name)) + "</p>")
                    continue
                fig_no += 1
                data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
                parts.append(f'<figure id="{_h(name)}"><img src="data:image/png;base64,{data}" '
                             f'alt="{_h(caption)}"><figcaption>Figure {fig_no}. {_h(caption)}'
                             f"</figcaption></figure>")
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"


def render_html(result: StudyResult, figures: Mapping[str, Path]) -> str:
    """The report as one self-contained HTML page (``report.html``).

    Parameters
    ----------
    result : StudyResult
        The study.
    figures : mapping of str to Path
        What ``write_figures`` drew, each embedded as a base64 data URI.

    Returns
    -------
    str
    """
    return html_page(build_document(result), figures)
