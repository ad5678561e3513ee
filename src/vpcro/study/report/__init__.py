"""The study's report: figures, the document, and its Markdown and HTML renderings.

``figures`` draws the counterparts of the paper's Section 4 figures; ``document`` builds the
report as ``blocks`` from the study's typed result, in the words of ``prose`` and the number
formats of ``numbers``; ``render`` writes those blocks as Markdown or as one HTML page.
"""

from .figures import FIGURES, LEVEL_FIGURE, write_figures
from .render import render_html, render_markdown

__all__ = ["FIGURES", "LEVEL_FIGURE", "render_html", "render_markdown", "write_figures"]
