"""The report's comparison with the paper across traffic periods (``StudyResult.periods``): one
measured column per period, the note on each period's sample, and the paper's directional
findings checked in words computed from each period's numbers."""

from __future__ import annotations

import dataclasses
import html
import re

import pytest

import vpcro
from vpcro.study import make_cases, pick_origins
from vpcro.study.report import render_html, render_markdown
from vpcro.study.summary import SocStudy, Summary

VEHICLES = ("CV", "HEV", "PHEV20", "BEV100")
SOCS = (0.9, 0.6, 0.4)
MAIN_ORIGINS, OTHER_ORIGINS = 15, 10
PAPER_HEADER = "| quantity | paper (Shanghai) | measured (this network) |"
DIFFER = "What differs from the paper, and why"


def _cases():
    lib = vpcro.load_vehicles()
    return make_cases([lib[n] for n in VEHICLES], SOCS)


@pytest.fixture(scope="module")
def porto():
    """Porto at its default period (am-peak) on a few origins, and off-peak on fewer."""
    cases = _cases()
    net = vpcro.load_network("porto")
    result = vpcro.run_study(net, cases, origins=pick_origins(net, MAIN_ORIGINS, 0), seed=0)
    off = vpcro.load_network("porto", period="off-peak")
    other = vpcro.run_study(off, cases, origins=pick_origins(off, OTHER_ORIGINS, 0), seed=0,
                            samples=False).summary
    return result, other


@pytest.fixture(scope="module")
def helsinki():
    cases = _cases()
    net = vpcro.load_network("helsinki")
    result = vpcro.run_study(net, cases, origins=pick_origins(net, 20, 0), seed=0)
    cheap = vpcro.run_study(net, cases, prices=vpcro.Prices(gasoline_usd_per_gal=1.0),
                            origins=pick_origins(net, 12, 1), seed=1, samples=False).summary
    return result, cheap


def _with_periods(result, periods):
    return dataclasses.replace(result, periods=dict(periods))


def _paper_section(md: str) -> str:
    return md[md.index("## The paper's numbers"):]


def _paper_table(md: str) -> list[list[str]]:
    lines = _paper_section(md).splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| quantity"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split(" | ")])
    return [rows[0], *rows[2:]]  # without the |---| line


def _finding(md: str, period: str) -> str:
    return next(line for line in md.splitlines() if line.startswith(f"- {period}: "))


def _changed(summary: Summary, label: str, other: str) -> float:
    m = next(m for socs in summary.vehicles.values() for m in socs.values() if m.label == label)
    return m.vs(other).changed_pct


def _fake(summary: Summary, changed: dict[tuple[str, str], float],
          soc: dict[float, float] | None = None, drop: tuple[str, ...] = ()) -> Summary:
    """``summary`` with some cases' shares of changed pairs set by hand (label, "distance" or
    "time") -> percent, the PHEV20's SOC study replaced, the vehicles in ``drop`` left out, and
    no period named by its network (the report heads it with its name in ``periods``)."""
    vehicles = {}
    for name, socs in summary.vehicles.items():
        if name in drop:
            continue
        vehicles[name] = {}
        for s, m in socs.items():
            for other in ("distance", "time"):
                if (m.label, other) in changed:
                    field = f"vs_shortest_{other}"
                    m = dataclasses.replace(m, **{field: dataclasses.replace(
                        getattr(m, field), changed_pct=changed[m.label, other])})
            vehicles[name][s] = m
    studies = dict(summary.soc_study)
    if soc is not None:
        studies["PHEV20"] = SocStudy(reference_soc=0.9, changed_pct=dict(soc))
    network = dataclasses.replace(summary.network, provenance={
        k: v for k, v in summary.network.provenance.items() if k != "period"})
    return dataclasses.replace(summary, network=network, vehicles=vehicles, soc_study=studies)


def test_each_period_has_a_column_headed_with_its_span_and_sample(porto):
    result, other = porto
    md = render_markdown(_with_periods(result, {"off-peak": other}), {})
    rows = _paper_table(md)
    main_col = f"measured, am-peak 07:45-08:45, {MAIN_ORIGINS} sampled origins (seed 0)"
    other_col = f"measured, off-peak 09:45-10:30, {OTHER_ORIGINS} sampled origins (seed 0)"
    assert rows[0] == ["quantity", "paper (Shanghai)", main_col, other_col]
    assert len(rows) == 11 and all(len(r) == 4 for r in rows)
    # The compared column is the compared period's own numbers, by the same helper.
    cv = {r[0]: r for r in rows}["CV: pairs changed, against shortest distance"]
    assert cv[1:] == ["81%", f"{_changed(result.summary, 'CV', 'distance'):.1f}%",
                      f"{_changed(other, 'CV', 'distance'):.1f}%"]
    soc = {r[0]: r for r in rows}["PHEV20: pairs whose route changes, SOC 90% → 40%"]
    assert soc[3] == f"{other.soc_study['PHEV20'].changed_pct_at(0.4):.1f}%"
    # The note under the table: the compared period's origins, seed and pairs per case.
    assert other.sampled and other.origins == OTHER_ORIGINS
    assert (f"off-peak 09:45-10:30, {other.pairs} pairs per case from {OTHER_ORIGINS} sampled "
            f"origins (seed 0)") in md
    assert "other traffic periods (simulated traffic)" in md
    assert f"### {DIFFER}" in md
    assert _finding(md, "am-peak 07:45-08:45") and _finding(md, "off-peak 09:45-10:30")


def test_html_has_the_same_columns_and_sections(porto):
    result, other = porto
    with_periods = _with_periods(result, {"off-peak": other})
    md, page = render_markdown(with_periods, {}), render_html(with_periods, {})
    assert (f"<th>measured, off-peak 09:45-10:30, {OTHER_ORIGINS} sampled origins (seed 0)</th>"
            in page)
    assert f"<h3>{DIFFER}</h3>" in page
    # The comparison in full (the glance at the top has the main study's column only).
    cells = re.sub(r"<td[^>]*>", "<td>", page[page.index("<h2>The paper&#x27;s numbers"):])
    row = re.search(r"<tr><td>CV: pairs changed, against shortest time</td>((?:<td>[^<]*</td>)*)"
                    r"</tr>", cells)
    assert row and row.group(1).count("<td>") == 3
    assert f"{_changed(other, 'CV', 'time'):.1f}%" in row.group(1)
    md_heads = [h.replace("\\", "") for h in re.findall(r"^#+ (.*)$", md, flags=re.MULTILINE)]
    assert md_heads == [html.unescape(h) for h in re.findall(r"<h\d>(.*?)</h\d>", page)]


def test_findings_are_worded_from_the_numbers(porto):
    result, other = porto
    against = _fake(other, {("CV", "distance"): 12.0, ("BEV100 @ 90%", "distance"): 30.0,
                            ("CV", "time"): 70.0, ("BEV100 @ 90%", "time"): 20.0},
                    soc={0.6: 4.0, 0.4: 1.5})
    agrees = _fake(other, {("CV", "distance"): 60.0, ("BEV100 @ 90%", "distance"): 40.0,
                           ("CV", "time"): 10.0, ("BEV100 @ 90%", "time"): 70.0},
                   soc={0.6: 2.0, 0.4: 5.0})
    # A tie, as the report rounds it, is not "more".
    tie = _fake(other, {("CV", "distance"): 33.31, ("BEV100 @ 90%", "distance"): 33.29},
                soc={0.6: 0.0, 0.4: 5.0})
    md = render_markdown(_with_periods(result, {"against": against, "agrees": agrees,
                                                "tie": tie}), {})
    no = _finding(md, "against")
    assert ("the CV changes more routes than the BEV100 @ 90% against the shortest-distance "
            "route: does not hold (CV 12.0%, BEV100 @ 90% 30.0%; paper: CV 81%, electrified "
            "58%)") in no
    assert ("the CV changes fewer routes than the BEV100 @ 90% against the shortest-time route: "
            "does not hold (CV 70.0%, BEV100 @ 90% 20.0%; paper: about 45% and 85%)") in no
    assert ("the PHEV20 changes more routes as its SOC falls 90% → 60% → 40%: does not hold "
            "(4.0% at 60% and 1.5% at 40%; paper: 3% and 10%)") in no
    yes = _finding(md, "agrees")
    assert "does not hold" not in yes and yes.count(": holds (") == 3
    assert "(CV 60.0%, BEV100 @ 90% 40.0%;" in yes and "(2.0% at 60% and 5.0% at 40%;" in yes
    tied = _finding(md, "tie")
    assert "shortest-distance route: does not hold (CV 33.3%, BEV100 @ 90% 33.3%" in tied
    assert "40%: does not hold (0.0% at 60%" in tied
    # Each compared period's header falls back to its name when its network has no period.
    assert _paper_table(md)[0][3] == f"measured, against, {OTHER_ORIGINS} sampled origins (seed 0)"
    assert "The verdict differs between periods for the CV changing more routes than the " \
           "BEV100 @ 90% against the shortest-distance route, the CV changing fewer routes than " \
           "the BEV100 @ 90% against the shortest-time route and the PHEV20 changing more " \
           "routes as its SOC falls:" in md


def test_a_case_missing_from_a_period_cannot_be_checked(porto):
    result, other = porto
    md = render_markdown(_with_periods(result, {"no CV": _fake(other, {}, drop=("CV",))}), {})
    line = _finding(md, "no CV")
    assert line.count("cannot be checked (not studied)") == 2
    assert "(CV —, BEV100 @ 90%" in line
    cv = {r[0]: r for r in _paper_table(md)}["CV: pairs changed, against shortest distance"]
    assert cv[3] == "—"


def test_without_periods_nothing_about_periods_appears(porto, helsinki):
    for result, other in (porto, helsinki):
        assert result.periods == {}
        md, page = render_markdown(result, {}), render_html(result, {})
        assert PAPER_HEADER in md
        assert [len(r) for r in _paper_table(md)] == [3] * 11
        assert "<th>measured (this network)</th></tr>" in page
        for text in (md, page):
            assert DIFFER not in text and "other traffic periods" not in text
            assert "sampled origins (seed" not in text and "does not hold" not in text
        # The reasons paragraph reads as before, without the periods' sentence.
        assert "Why they may differ" in md
        assert "(see the network's provenance below). How many routes change" in md
        # Adding periods changes only the comparison with the paper.
        added = render_markdown(_with_periods(result, {"other": other}), {})
        cut = "## The paper's numbers"
        assert added[:added.index(cut)] == md[:md.index(cut)]
        assert added != md


def test_main_network_without_periods_still_heads_its_column(helsinki):
    result, cheap = helsinki
    assert result.summary.network.period is None
    md = render_markdown(_with_periods(result, {"cheap gasoline": cheap}), {})
    assert _paper_table(md)[0][2:] == [
        "measured (this network), 20 sampled origins (seed 0)",
        "measured, cheap gasoline, 12 sampled origins (seed 1)"]
    assert _finding(md, "this study") and _finding(md, "cheap gasoline")
    assert (f"cheap gasoline, {cheap.pairs} pairs per case from 12 sampled origins (seed 1)"
            in md)
    assert f"The first measured column is the study above: {result.summary.pairs} pairs" in md


def test_findings_alike_at_every_period_are_said_to_be(porto):
    result, other = porto
    numbers = {("CV", "distance"): 60.0, ("BEV100 @ 90%", "distance"): 40.0,
               ("CV", "time"): 10.0, ("BEV100 @ 90%", "time"): 70.0}
    main = dataclasses.replace(result, summary=_fake(result.summary, numbers,
                                                     soc={0.6: 1.0, 0.4: 2.0}))
    md = render_markdown(_with_periods(main, {"alike": _fake(other, numbers,
                                                             soc={0.6: 2.0, 0.4: 5.0})}), {})
    assert "Each finding that could be checked comes out the same at every period" in md
    assert "The verdict differs" not in md and "does not hold" not in md
