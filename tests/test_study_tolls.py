"""The study with and without tolls (``study.tolls``) specified as tests.

* By default a network with tolled segments and a toll rate of its own (Porto's motorway toll)
  is also studied at that rate, from the compared periods' sample of origins; a network without
  tolls, a rate equal to the study's, or an empty ``--compare-toll-rate`` studies none.
* The tolled study's figures are exactly those of the study run at that rate directly on the
  same origins; ``summary.json`` carries both studies.
* The report shows both side by side, in words computed from the two summaries, and the
  value-of-time figure draws the tolled study's curves dashed in each powertrain's colour.
* A study interrupted in its tolled part resumes without computing the finished chunks again,
  and writes the folder an uninterrupted run writes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from clirun import one_line_error, run_cli

import vpcro
from vpcro._errors import VpcroError
from vpcro._io import work_folder
from vpcro.study import compared_tolls, make_cases, pick_origins, run_study
from vpcro.study.checkpoint import Checkpoint
from vpcro.study.chunks import chunk_origins
from vpcro.study.output import StudyCallbacks, StudyOptions, run_and_write_study
from vpcro.study.periods import compare_origins
from vpcro.study.report import figures as report_figures
from vpcro.study.report import prose
from vpcro.study.timevalue import DEFAULT_VALUES_OF_TIME

MAIN_ORIGINS, TOLL_ORIGINS = 12, 6
CHUNK = 3 * 2820  # Porto: about three origins a chunk


@pytest.fixture(scope="module")
def porto():
    return vpcro.load_network("porto")


@pytest.fixture(scope="module")
def cases(library):
    return make_cases([library[v] for v in ("CV", "HEV", "PHEV20", "BEV100")], [0.9, 0.4],
                      ["PHEV20"])


@pytest.fixture(scope="module")
def chosen(porto):
    return pick_origins(porto, MAIN_ORIGINS, 0)


def options(porto, chosen, **kwargs) -> StudyOptions:
    tolls = compared_tolls(porto, vpcro.Prices(), chosen, count=TOLL_ORIGINS, seed=0)
    return StudyOptions(origins=chosen, seed=0, dataset="none", pairs_per_chunk=CHUNK,
                        tolls=tolls, **kwargs)


@pytest.fixture(scope="module")
def studied(porto, cases, chosen, tmp_path_factory):
    out = tmp_path_factory.mktemp("tolls") / "study"
    written = run_and_write_study(porto, cases, out, options(porto, chosen))
    return out, written.result


def digests(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_tolled_network_is_also_studied_at_its_own_rate_from_a_sample(porto, chosen):
    rate, source = porto.toll_rate
    tolls = compared_tolls(porto, vpcro.Prices(), chosen, count=TOLL_ORIGINS, seed=0)
    assert (tolls.rate, tolls.source) == (rate, source) and rate > 0 and porto.has_tolls
    np.testing.assert_array_equal(tolls.origins,
                                  compare_origins(porto, chosen, TOLL_ORIGINS, 0))
    assert len(tolls.origins) == TOLL_ORIGINS
    assert tolls.prices(vpcro.Prices(gasoline_usd_per_gal=3.0)) == vpcro.Prices(
        gasoline_usd_per_gal=3.0, toll_rate_usd_per_mi=rate)
    # Another rate, as asked; the main study's own rate: nothing to compare.
    assert compared_tolls(porto, vpcro.Prices(), chosen, rate=0.5, source="x").rate == 0.5
    assert compared_tolls(porto, vpcro.Prices(toll_rate_usd_per_mi=rate), chosen) is None
    # The study at the network's rate, compared with the paper's without tolls.
    back = compared_tolls(porto, vpcro.Prices(toll_rate_usd_per_mi=rate), chosen, rate=0.0)
    assert back.rate == 0.0


def test_no_tolls_to_compare_without_tolled_segments(chosen):
    helsinki = vpcro.load_network("helsinki")
    assert not helsinki.has_tolls
    assert compared_tolls(helsinki, vpcro.Prices(), np.arange(5)) is None
    with pytest.raises(VpcroError, match="no tolled segments"):
        compared_tolls(helsinki, vpcro.Prices(), np.arange(5), rate=0.2)


def test_a_toll_rate_out_of_range_is_refused(porto, chosen):
    for bad in (-0.1, 6.0, float("nan"), float("inf")):
        with pytest.raises(VpcroError, match="--compare-toll-rate"):
            compared_tolls(porto, vpcro.Prices(), chosen, rate=bad)


def test_the_tolled_study_is_the_study_at_that_rate_on_the_same_origins(porto, cases, studied):
    _, result = studied
    t = result.tolls
    direct = run_study(porto, cases, prices=vpcro.Prices(toll_rate_usd_per_mi=t.rate),
                       origins=compare_origins(porto, result.origins, TOLL_ORIGINS, 0), seed=0,
                       samples=False, values_of_time=DEFAULT_VALUES_OF_TIME)
    assert t.summary.to_dict() == direct.summary.to_dict()
    assert t.tolled_segments == int(porto.toll.sum()) > 0
    # The untolled study is the paper's: no tolls; the tolls change the routes that change.
    assert result.summary.prices.toll_rate_usd_per_mi == 0.0
    untolled = run_study(porto, cases, origins=direct.origins, seed=0, samples=False)
    assert untolled.summary.to_dict() != direct.summary.to_dict()


def test_summary_json_carries_both_studies(studied):
    out, result = studied
    doc = json.loads((out / "summary.json").read_text())
    t = doc["compared_tolls"]
    assert t["toll_rate_usd_per_mi"] == result.tolls.rate
    assert t["toll_rate_source"] == result.tolls.source
    assert t["tolled_segments"] == result.tolls.tolled_segments
    assert t["prices"]["toll_rate_usd_per_mi"] == result.tolls.rate
    assert doc["prices"]["toll_rate_usd_per_mi"] == 0.0
    assert t["origins"] == TOLL_ORIGINS and t["sampled"] and doc["origins"] == MAIN_ORIGINS
    assert t["values_of_time_usd_per_h"] == list(DEFAULT_VALUES_OF_TIME)
    want = json.loads(json.dumps(result.tolls.summary.to_dict()))
    assert t["vehicles"] == want["vehicles"] and t["soc_study"] == want["soc_study"]
    assert "definitions" not in t and "paper" not in t


def test_the_report_shows_both_side_by_side_in_their_own_numbers(studied, cases):
    out, result = studied
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    other = prose.toll_label(result.tolls.rate)
    assert other == f"tolls ${result.tolls.rate:g}/mi"
    section = md[md.index(f"## {prose.TOLLS_HEADING}"):md.index(f"## {prose.TRAFFIC_HEADING}")]
    assert prose.TOLLS_HEADING in html
    assert f"changed vs SD, {prose.TOLLS_NONE_LABEL} | changed vs SD, {other}" in section
    assert result.tolls.source in section
    s, t = result.summary, result.tolls.summary
    for c in cases:
        m, x = s.for_case(c), t.for_case(c)
        row = next(line for line in section.splitlines() if line.startswith(f"| {c.label} |"))
        cells = [cell.strip() for cell in row.strip("|").split("|")]
        assert cells[1:] == [f"{v:.1f}%" for v in (
            m.vs_shortest_distance.changed_pct, x.vs_shortest_distance.changed_pct,
            m.vs_shortest_distance.avg_saving_pct, x.vs_shortest_distance.avg_saving_pct,
            m.vs_shortest_time.changed_pct, x.vs_shortest_time.changed_pct,
            m.vs_shortest_time.avg_saving_pct, x.vs_shortest_time.avg_saving_pct)]
    cv = next(c for c in cases if c.vehicle.name == "CV")
    st = t.for_case(cv).vs_shortest_time
    assert (f"At {other} the CV's least-cost route is strictly cheaper than the shortest-time "
            f"route on {st.changed_pct:.1f}% of the pairs "
            f"({s.for_case(cv).vs_shortest_time.changed_pct:.1f}% at no tolls)") in section
    # The paper's findings, checked at each rate, and what the tolls do to them.
    assert prose.TOLLS_FINDINGS in section
    assert f"- {prose.TOLLS_NONE_LABEL}: the CV changes more routes" in section
    assert f"- {other}: the CV changes more routes" in section
    assert (prose.TOLLS_SAME in section) != ("Tolls turn the verdict on" in section)
    vmax = f"{DEFAULT_VALUES_OF_TIME[-1]:g}"
    assert (f"at ${vmax}/h the CV's share is "
            f"{t.for_case(cv).value_of_time[vmax]['changed_pct']:.1f}%") in section
    assert prose.TOLLS_SAMPLED.format(other=other) in section
    assert prose.CAPTION_TOLLS.split("{")[0] in md  # the figure's caption names the dashes


def test_the_value_of_time_figure_draws_the_tolled_curves_dashed(studied, cases):
    _, result = studied
    assert report_figures.tolls_curves(result)
    fig = report_figures._fig_value_of_time(result)
    ax = fig.axes[0]
    curves = [line for line in ax.get_lines() if len(line.get_xdata()) > 1]
    solid = {line.get_label(): line for line in curves if line.get_linestyle() == "-"}
    dashed = [line for line in curves if line.get_linestyle() == "--"]
    refs = [c for c in cases if c.soc == 0.9]
    assert set(solid) == {c.label for c in refs} and len(dashed) == len(refs)
    t = result.tolls.summary
    for c, line in zip(refs, dashed):
        assert line.get_color() == solid[c.label].get_color()
        np.testing.assert_allclose(line.get_ydata(), [
            t.for_case(c).value_of_time[f"{v:g}"]["changed_pct"]
            for v in DEFAULT_VALUES_OF_TIME])
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend[-2:] == [prose.TOLLS_NONE_LABEL, prose.toll_label(result.tolls.rate)]


def test_an_interrupted_tolled_study_resumes_without_redoing_its_chunks(
        porto, cases, chosen, studied, tmp_path, monkeypatch):
    import vpcro.study.run as run

    out = tmp_path / "study"

    def stop(done, total):
        if done == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_and_write_study(porto, cases, out, options(porto, chosen),
                            callbacks=StudyCallbacks(tolls=stop))
    assert not out.exists()
    main_chunks = len(chunk_origins(chosen, porto.n_nodes, CHUNK))
    toll_chunks = len(chunk_origins(compare_origins(porto, chosen, TOLL_ORIGINS, 0),
                                    porto.n_nodes, CHUNK))
    assert main_chunks > 1 and toll_chunks > 1
    # The main study's chunks, and the tolled study's first one.
    assert Checkpoint(work_folder(out)).count() == main_chunks + 1
    routed = []
    real = run.route_chunk_parts
    monkeypatch.setattr(run, "route_chunk_parts",
                        lambda *a, **k: routed.append(1) or real(*a, **k))
    result = run_and_write_study(porto, cases, out, options(porto, chosen)).result
    assert (result.chunks_resumed, result.chunks_computed) == (main_chunks, 0)
    assert len(routed) == toll_chunks - 1  # only the tolled study's unfinished chunks
    assert result.tolls.summary.to_dict() == studied[1].tolls.summary.to_dict()
    assert digests(out) == digests(studied[0])


def test_the_cli_studies_the_network_rate_by_default_and_none_when_asked(capsys, tmp_path):
    out = tmp_path / "s"
    code, text, err = run_cli(capsys, "study", "porto", "--vehicles", "CV,BEV100",
                              "--soc-vehicles", "", "--origins", 4, "--compare-origins", 2,
                              "--compare-periods", "", "--values-of-time", "",
                              "--dataset", "none", "--no-figures", "--out", out,
                              "--workers", 1)
    assert code == 0, err
    doc = json.loads((out / "summary.json").read_text())
    t = doc["compared_tolls"]
    rate = vpcro.load_network("porto").toll_rate[0]
    assert t["toll_rate_usd_per_mi"] == rate and t["origins"] == 2
    line = next(x for x in text.splitlines() if x.startswith(f"  tolls ${rate:g}/mi"))
    assert f"on {t['tolled_segments']} tolled segments, 2 sampled origins" in line
    cv = t["vehicles"]["CV"]["soc"]["0.9"]["vs_shortest_time"]["changed_pct"]
    assert any(x.strip().startswith("CV") and f"vs shortest time {cv:5.1f}%" in x
               for x in text.splitlines())
    code, text, err = run_cli(capsys, "study", "porto", "--vehicles", "CV", "--origins", 3,
                              "--compare-periods", "", "--compare-toll-rate", "",
                              "--values-of-time", "", "--dataset", "none", "--no-figures",
                              "--out", tmp_path / "none", "--workers", 1)
    assert code == 0, err
    assert "compared_tolls" not in json.loads((tmp_path / "none" / "summary.json").read_text())
    assert "tolled segments" not in text


@pytest.mark.parametrize("network, value, says", [
    ("porto", "abc", "--compare-toll-rate must be a toll in $ per mile"),
    ("porto", "9", "--compare-toll-rate"),
    ("helsinki", "0.2", "has no tolled segments"),
])
def test_a_bad_compare_toll_rate_is_one_line(capsys, tmp_path, network, value, says):
    code, _, err = run_cli(capsys, "study", network, "--origins", 2, "--compare-toll-rate",
                           value, "--dataset", "none", "--no-figures", "--out",
                           tmp_path / "s")
    one_line_error(code, err, says)
    assert not (tmp_path / "s").exists()
