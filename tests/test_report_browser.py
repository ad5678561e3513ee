"""The study's report page (``report.html``) in a real browser: on a phone-sized screen
(390 x 844) nothing is wider than the screen, so no table or figure is cut off or scrolls the
page sideways; on a desktop the tables are still tables.

Skipped when Playwright or /usr/bin/chromium is missing, unless ``VPCRO_REQUIRE_BROWSER=1``
(as in CI), which turns the skip into a failure.
"""

from __future__ import annotations

import pytest

from browser import CHROMIUM, CHROMIUM_ARGS, require_browser

require_browser()

from playwright.sync_api import sync_playwright  # noqa: E402
from test_report import _result  # noqa: E402

from vpcro.study import report  # noqa: E402

#: What sticks out past the screen's right edge: the page's own width and every table, row,
#: cell, figure, image and text block that shows (CSS pixels).
_WIDEST = """() => {
  const out = {page: document.documentElement.scrollWidth, over: []};
  for (const el of document.querySelectorAll('table, tr, td, th, figure, img, p, li, h1, h2')) {
    // A header row kept for screen readers in a 1-pixel clip shows nothing.
    const head = el.closest('thead');
    if (head && head.getBoundingClientRect().width <= 1) continue;
    const r = el.getBoundingClientRect();
    if (r.width && r.right > window.innerWidth + 0.5) {
      out.over.push(el.tagName + ' ' + Math.round(r.right) + ': '
                    + el.textContent.slice(0, 40));
    }
  }
  out.tables = [...document.querySelectorAll('table')].map(t => getComputedStyle(t).display);
  return out;
}"""


@pytest.fixture(scope="module")
def page_file(tmp_path_factory):
    """A report page with its figures, written as ``vpcro study`` writes it."""
    result = _result()
    folder = tmp_path_factory.mktemp("report-page")
    figures = report.write_figures(result, folder)
    path = folder / "report.html"
    path.write_text(report.render_html(result, figures), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def _measure(browser, path, width: int, height: int) -> dict:
    context = browser.new_context(viewport={"width": width, "height": height},
                                  device_scale_factor=1)
    try:
        page = context.new_page()
        page.goto(path.as_uri())
        return page.evaluate(_WIDEST)
    finally:
        context.close()


def test_nothing_is_wider_than_a_phone(browser, page_file):
    seen = _measure(browser, page_file, 390, 844)
    assert seen["tables"], "the page has no table to check"
    assert seen["over"] == [], "wider than the screen: " + "; ".join(seen["over"][:5])
    assert seen["page"] <= 390


def test_a_desktop_still_shows_tables_as_tables(browser, page_file):
    seen = _measure(browser, page_file, 1280, 900)
    assert set(seen["tables"]) == {"table"}
    assert seen["over"] == [] and seen["page"] <= 1280
