"""The study's report: figures, the document, and its Markdown and HTML renderings."""

from .document import FIGURES, render_html, render_markdown, write_figures

__all__ = ["FIGURES", "render_html", "render_markdown", "write_figures"]
