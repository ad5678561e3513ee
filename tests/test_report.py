"""The study report: figures, Markdown and self-contained HTML from a hand-made StudyResult
(its summary typed by hand; its map trips and battery reach made by the study's own code)."""

from __future__ import annotations

import base64
import dataclasses
import html
import itertools
import re
from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro.core.network import build_network
from vpcro.core.pricing import price_route
from vpcro.core.traffic import CLASSES
from vpcro.study import report
from vpcro.study.cases import STRATEGIES, Case
from vpcro.study.metrics import battery_reach
from vpcro.study.results import SAVING_BIN_PCT, SAVING_BINS, StudyResult, saving_bins
from vpcro.study.samples import make_sample
from vpcro.study.stats import CaseTally, Tally, fixed_sum
from vpcro.study.summary import (
    PAPER,
    CaseSummary,
    ChangedRoutes,
    NetworkInfo,
    SocStudy,
    Summary,
)

mpl_image = pytest.importorskip("matplotlib.image")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
LICENCE = "ODbL-1.0 (Open Database License), https://www.openstreetmap.org/copyright"
ATTRIBUTION = "© OpenStreetMap contributors"
TRAFFIC = "SIMULATED, not measured: SUMO morning peak, speeds classed >= 0.75 low, >= 0.5 average"

# Distinctive measured numbers, looked for in the rendered report.
CHANGED = {"CV": 72.4, "HEV": 41.7, "PHEV20 @ 90%": 38.6, "PHEV20 @ 40%": 44.1,
           "BEV100 @ 90%": 33.3}
SOC_CHANGED_40 = 12.9


def _grid_network(name: str = "Test grid (simulated traffic)"):
    """A 3 x 3 street grid near Helsinki, every street two-way, mixed traffic."""
    ids = [f"{r}{c}" for r in "ABC" for c in "123"]
    lon = [24.940 + 0.004 * (i % 3) for i in range(9)]
    lat = [60.165 + 0.002 * (i // 3) for i in range(9)]
    tail, head, length, traffic = [], [], [], []
    streets = [(0, 1, 0), (1, 2, 2), (3, 4, 1), (4, 5, 0), (6, 7, 2), (7, 8, 1),
               (0, 3, 2), (3, 6, 0), (1, 4, 1), (4, 7, 2), (2, 5, 0), (5, 8, 1)]
    for u, v, cls in streets:
        for a, b in ((u, v), (v, u)):
            tail.append(a)
            head.append(b)
            length.append(0.25 if abs(a - b) == 1 else 0.14)
            traffic.append(cls)
    meta = {"name": name, "source": "hand-made test grid", "attribution": ATTRIBUTION,
            "licence": LICENCE, "traffic": TRAFFIC}
    return build_network(ids, lon, lat, tail=tail, head=head, length_mi=length,
                         traffic=traffic, metadata=meta)


def _route(net, nodes, vehicle, soc, objective="cost"):
    segs = []
    for a, b in itertools.pairwise(nodes):
        u, v = net.node_index(a), net.node_index(b)
        segs.append(next(s for s in net.segments_from(u) if int(net.head[s]) == v))
    return price_route(net, segs, vehicle, soc=soc, objective=objective)


def _metrics(label: str, changed: float) -> CaseSummary:
    shares = {"low": 0.5, "average": 0.3, "heavy": 0.2}
    return CaseSummary(
        label=label, pairs=2,
        vs_shortest_distance=ChangedRoutes(changed_pct=changed, changed_pairs=1,
                                           avg_saving_pct=6.4, max_saving_pct=27.8),
        vs_shortest_time=ChangedRoutes(changed_pct=changed / 2, changed_pairs=1,
                                       avg_saving_pct=9.1, max_saving_pct=31.6),
        traffic_shares={"distance": {s: dict(shares) for s in STRATEGIES},
                        "time": {s: {"low": 0.2, "average": 0.35, "heavy": 0.45}
                                 for s in STRATEGIES}},
        mean_distance_mi={"distance": 0.61, "time": 0.72, "cost": 0.66},
        mean_time_h={"distance": 0.040, "time": 0.035, "cost": 0.037},
        mean_cost_usd={"distance": 0.051, "time": 0.053, "cost": 0.048},
        infeasible_pct={s: 0.0 for s in STRATEGIES},
    )


def _pairs(net, cases) -> dict[str, np.ndarray]:
    """Two ordered pairs per case, every column of the contract."""
    trips = [("A1", ["A1", "A2", "A3", "B3", "C3"], ["A1", "B1", "C1", "C2", "C3"]),
             ("C3", ["C3", "C2", "C1", "B1", "A1"], ["C3", "B3", "A3", "A2", "A1"])]
    cols: dict[str, list] = {}

    def put(key, value):
        cols.setdefault(key, []).append(value)

    for case in cases:
        for k, (o, short, other) in enumerate(trips):
            put("origin", o)
            put("destination", short[-1])
            put("vehicle", case.vehicle.name)
            put("soc", case.soc)
            put("case", case.label)
            routes = {"distance": _route(net, short, case.vehicle, case.soc, "distance"),
                      "time": _route(net, other, case.vehicle, case.soc, "time"),
                      "cost": _route(net, other, case.vehicle, case.soc, "cost")}
            for s, r in routes.items():
                put(f"{s}_distance_mi", r.distance_mi)
                put(f"{s}_time_h", r.time_h)
                put(f"{s}_cost_usd", r.cost_usd)
                put(f"{s}_kwh", r.electricity_kwh)
                put(f"{s}_gal", r.gasoline_gal)
                put(f"{s}_feasible", r.feasible)
                for c in CLASSES:
                    put(f"{s}_{c}_mi", r.distance_by_traffic_mi[c])
                    put(f"{s}_{c}_h", r.time_by_traffic_h[c])
            put("changed_vs_distance", k == 0)
            put("changed_vs_time", k == 1)
            put("saving_vs_distance_pct", 4.2 + len(cols["case"]) if k == 0 else 0.0)
            put("saving_vs_time_pct", 2.5 + len(cols["case"]) if k == 1 else 0.0)
            put("changed_vs_top_soc", case.label == "PHEV20 @ 40%" and k == 0)
    return {k: np.asarray(v) for k, v in cols.items()}


def _result(net=None, *, samples=("cv_hev", "phev_soc")) -> StudyResult:
    net = net or _grid_network()
    lib = vpcro.load_vehicles()
    cases = [Case(lib["CV"], 0.9), Case(lib["HEV"], 0.9), Case(lib["PHEV20"], 0.9),
             Case(lib["PHEV20"], 0.4), Case(lib["BEV100"], 0.9)]
    vehicles: dict = {}
    for c in cases:
        vehicles.setdefault(c.vehicle.name, {})[c.soc] = _metrics(c.label, CHANGED[c.label])
    summary = Summary(
        network=NetworkInfo.from_network(net), prices=vpcro.Prices(), origins=9, pairs=2,
        sampled=False, seed=None,
        definitions={"changed_pct": "Share of pairs whose least-cost route is strictly cheaper.",
                     "avg_saving_pct": "Mean saving over the changed pairs."},
        vehicles=vehicles,
        soc_study={"PHEV20": SocStudy(reference_soc=0.9, changed_pct={0.4: SOC_CHANGED_40})},
        paper=PAPER,
    )
    made = {
        "cv_hev": make_sample("CV and HEV least cost against shortest distance", {
            "shortest distance": _route(net, ["A1", "A2", "A3", "B3", "C3"], lib["CV"], 0.9,
                                        "distance"),
            "CV least cost": _route(net, ["A1", "B1", "C1", "C2", "C3"], lib["CV"], 0.9),
            "HEV least cost": _route(net, ["A1", "A2", "B2", "C2", "C3"], lib["HEV"], 0.9)},
            origin="A1", destination="C3"),
        "phev_soc": make_sample("PHEV20 least cost at 90% and 31%", {
            "PHEV20 least cost @ 90%": _route(net, ["A1", "A2", "B2", "B3", "C3"],
                                              lib["PHEV20"], 0.9),
            # Low enough for the battery to run out on the way (a tick on the breakdown bar).
            "PHEV20 least cost @ 31%": _route(net, ["A1", "B1", "B2", "C2", "C3"],
                                              lib["PHEV20"], 0.31)},
            origin="A1", destination="C3"),
    }
    pairs = _pairs(net, cases)
    return StudyResult(net=net, cases=cases, prices=vpcro.Prices(),
                       origins=np.arange(net.n_nodes), summary=summary,
                       samples={k: made[k] for k in samples},
                       reach=battery_reach(_tally(pairs, cases), cases),
                       saving_counts=_saving_counts(pairs, cases))


def _tally(pairs, cases) -> Tally:
    """The tallies the battery's reach is read from, of each case's pairs."""
    out = []
    for case in cases:
        mine = pairs["case"] == case.label
        trips = pairs["cost_distance_mi"][mine]
        out.append(CaseTally(pairs=len(trips), sums={"cost_distance_mi": fixed_sum(trips)},
                             counts={"gasoline": int(np.count_nonzero(pairs["cost_gal"][mine]))},
                             maxima={"cost_distance_mi": float(trips.max())}))
    return Tally(out)


def _saving_counts(pairs, cases) -> dict[str, np.ndarray]:
    """The changed pairs' savings histograms per case, as the study counts them."""
    out = {}
    for other in ("distance", "time"):
        rows = []
        for case in cases:
            mine = (pairs["case"] == case.label) & pairs[f"changed_vs_{other}"]
            rows.append(np.bincount(saving_bins(pairs[f"saving_vs_{other}_pct"][mine]),
                                    minlength=SAVING_BINS))
        out[other] = np.stack(rows)
    return out


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    result = _result()
    folder = tmp_path_factory.mktemp("report")
    figures = report.write_figures(result, folder)
    return result, folder, figures, report.render_markdown(result, figures), \
        report.render_html(result, figures)


def test_every_figure_is_a_real_png(rendered):
    _, folder, figures, _, _ = rendered
    assert set(figures) == set(report.FIGURES)
    for name, path in figures.items():
        assert path.parent == folder and path.name == f"{name}.png"
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 10_000, name
        pixels = mpl_image.imread(path)
        assert pixels.ndim == 3 and min(pixels.shape[:2]) > 300, name
        assert float(np.var(pixels[..., :3])) > 0, f"{name} is blank"
        assert b"Software" not in data, name  # no tool/version tag in the file


def test_figures_are_byte_identical_across_runs(rendered, tmp_path):
    result, _, figures, _, _ = rendered
    again = report.write_figures(result, tmp_path)
    for name, path in figures.items():
        assert again[name].read_bytes() == path.read_bytes(), name


def test_html_is_self_contained(rendered):
    _, _, figures, _, page = rendered
    assert page.startswith("<!DOCTYPE html>")
    for name, path in figures.items():
        uri = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")
        assert f'src="{uri}"' in page, name
    assert "<script" not in page.lower()
    assert "<link" not in page.lower() and "@import" not in page and "url(" not in page
    assert re.findall(r"""(?:src|href)\s*=\s*(?!["']?data:)""", page) == []
    # The only web addresses are the licence's, in text.
    for url in re.findall(r"https?://[^\s<>\"';,)]+", page):
        assert url in LICENCE, url
    assert page.count('src="data:image/png;base64,') == len(figures)


def test_report_holds_measured_and_paper_numbers(rendered):
    _, _, _, md, page = rendered
    for text in (md, page):
        for label, changed in CHANGED.items():
            assert f"{changed:.1f}%" in text, label
        assert f"{CHANGED['CV'] / 2:.1f}%" in text  # changed vs shortest time
        assert "27.8%" in text and "31.6%" in text and "6.4%" in text
        assert f"{SOC_CHANGED_40:.1f}%" in text
        assert "52.8 / 32.1 / 16.4" in text  # CV conversion factors
        assert "5.94" in text and "0.99" in text  # PHEV20 usable kWh at 90% and 40%
        assert "$0.114/kWh" in text and "$2.75/US gal" in text
        assert "Share of pairs whose least-cost route is strictly cheaper." in text
        assert "simulated, not measured" in text
        assert ATTRIBUTION in text and "openstreetmap.org/copyright" in text
    # The paper's numbers beside the measured ones, row by row (each cell names its column).
    page = re.sub(r"<td[^>]*>", "<td>", page)
    cell = "</td><td>"
    assert f"CV: pairs changed, against shortest distance{cell}81%{cell}72.4%" in page
    assert f"CV: average saving on changed pairs, against shortest distance{cell}15%{cell}6.4%" \
        in page
    assert f"CV: maximum saving, against shortest distance{cell}60%{cell}27.8%" in page
    row = re.search(r"electrified vehicles: pairs changed, against shortest distance"
                    r"</td><td>58%</td><td>([^<]*)</td>", page)
    assert row and "33.3" in row.group(1) and "41.7" in row.group(1)
    assert "electrified vehicles: average saving on changed pairs, against shortest distance" \
           f"{cell}6%" in page
    assert f"electrified vehicles: maximum saving, against shortest distance{cell}30%" in page
    assert f"CV: pairs changed, against shortest time{cell}45%{cell}36.2%" in page
    assert f"electrified vehicles: pairs changed, against shortest time{cell}85%" in page
    assert f"SOC 90% → 40%{cell}10%{cell}{SOC_CHANGED_40:.1f}%" in page
    assert "SOC 90% → 60%" in page and "3%" in page
    assert "Why they may differ" in page and "simulated traffic" in page
    assert "| CV: pairs changed, against shortest distance | 81% | 72.4% |" in md


def test_markdown_references_every_figure_by_file_name(rendered):
    _, folder, figures, md, _ = rendered
    for path in figures.values():
        assert f"]({path.name})" in md
    assert str(folder) not in md
    assert md.count("![") == len(figures)
    for n in range(1, len(figures) + 1):
        assert f"*Figure {n}. " in md


def test_html_and_markdown_have_the_same_sections(rendered):
    _, _, _, md, page = rendered
    md_heads = re.findall(r"^#+ (.*)$", md, flags=re.MULTILINE)
    html_heads = [html.unescape(h) for h in re.findall(r"<h\d>(.*?)</h\d>", page)]
    assert [h.replace("\\", "") for h in md_heads] == html_heads
    assert len(html_heads) >= 8


def test_missing_sample_is_reported(tmp_path):
    result = _result(samples=("cv_hev",))
    # Ids as a study may hand them over (numpy scalars read back from a column) are taken as
    # well.
    s = result.samples["cv_hev"]
    result.samples["cv_hev"] = dataclasses.replace(s, origin=np.str_(s.origin))
    figures = report.write_figures(result, tmp_path)
    assert "map_phev_soc" not in figures and "map_cv_hev" in figures
    assert not (tmp_path / "map_phev_soc.png").exists()
    md = report.render_markdown(result, figures)
    page = report.render_html(result, figures)
    for text in (md, page):
        assert text.count("sample missing") == 1
        assert "map_phev_soc.png" not in text and "map_cv_hev" in text
        assert f"{CHANGED['PHEV20 @ 90%']:.1f}%" in text
    none = _result(samples=())
    maps_left_out = {k: v for k, v in figures.items() if not k.startswith("map_")}
    assert report.render_html(none, maps_left_out).count("sample missing") == 2
    assert report.render_markdown(none, maps_left_out).count("sample missing") == 2


def test_html_escapes_the_network_name(tmp_path):
    name = '<script>alert("x")</script> & Co'
    net = _grid_network(name)
    result = _result(net, samples=())
    result.summary.definitions["<b>tag</b>"] = "a | pipe and *stars*"
    page = report.render_html(result, {})
    assert "<script" not in page and "<b>" not in page
    assert "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; Co" in page
    md = report.render_markdown(result, {})
    assert "<script" not in md and "<b>" not in md
    assert "a \\| pipe and \\*stars\\*" in md


def test_report_shows_the_studys_reach_and_repriced_routes(rendered):
    """The battery's reach and each sample route priced for each vehicle state come from the
    study (``StudyResult.reach``, ``Sample.repriced``); the report writes them out."""
    result, _, _, md, page = rendered
    (reach,) = result.reach
    assert reach.case.label == "PHEV20 @ 40%"
    repriced = result.samples["phev_soc"].repriced["PHEV20 least cost @ 90%"][1]
    for text in (md, page):
        assert f"At 40% the PHEV20 has {reach.usable_kwh:.2f} kWh usable" in text
        assert f"longest is {reach.longest_trip_mi:.2f} mi" in text
        assert text.count("Each route priced for each vehicle and state of charge") == 2
        assert f"${repriced.cost_usd:.4f}" in text


def test_the_report_prices_nothing():
    """Every figure is the study's; no module of the report prices a route or a tree."""
    for path in Path(report.__file__).parent.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        assert "price_route" not in text and "price_trees" not in text, path.name


def test_a_study_without_a_plug_in_hybrid_says_why_it_has_no_soc_study():
    result = _result(samples=())
    no_soc = dataclasses.replace(result.summary, soc_study={})
    without_plug_in = dataclasses.replace(result, cases=result.cases[:2], summary=no_soc,
                                          reach=())
    with_plug_in = dataclasses.replace(result, summary=no_soc, reach=())
    for text in (report.render_markdown(without_plug_in, {}),
                 html.unescape(report.render_html(without_plug_in, {}))):
        assert report.prose.NO_PLUG_IN_HYBRID in text
    for text in (report.render_markdown(with_plug_in, {}),
                 html.unescape(report.render_html(with_plug_in, {}))):
        assert report.prose.NO_SOC_STUDY in text and report.prose.NO_PLUG_IN_HYBRID not in text


def test_shifted_right_keeps_its_distance_from_every_piece():
    from vpcro.study.report.figures import _shift_right

    # East, then north, then a repeated point: right of east is south, right of north is east.
    got = _shift_right(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0]]), 0.1)
    np.testing.assert_allclose(got, [[0.0, -0.1], [1.1, -0.1], [1.1, 1.0]])
    # A U-turn's point is moved at most twice the distance.
    turn = _shift_right(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1e-9]]), 0.1)
    assert np.all(np.hypot(*(turn - [[0.0, 0.0], [1.0, 0.0], [0.0, 1e-9]]).T) <= 0.2 + 1e-12)
    one = np.array([[2.0, 3.0]])
    np.testing.assert_array_equal(_shift_right(one, 0.1), one)


def test_map_draws_the_two_directions_of_a_road_side_by_side():
    """A two-way road west-east and a one-way road north from its east end: the eastbound
    direction is drawn below the westbound one (each on its right), a fixed number of points
    apart, and the one-way road on its centre line."""
    from vpcro.study.report import figures

    net = build_network(["w", "e", "n"], [24.940, 24.944, 24.944], [60.165, 60.165, 60.167],
                        tail=[0, 1, 1], head=[1, 0, 2], length_mi=[0.14, 0.14, 0.14],
                        traffic=[0, 2, 1])
    with figures._style():
        fig = figures._new_figure(4.0, 3.0)
        ax = fig.subplots()
        ax.set_xlim(24.939, 24.945)
        ax.set_ylim(60.164, 60.168)
        figures._draw_network(ax, net, fig)
        fig.canvas.draw()
    drawn = {}  # colour -> the drawn line's pixels
    for coll in ax.collections:
        colour = tuple(np.round(coll.get_edgecolor()[0][:3], 3))
        (path,) = coll.get_paths()
        drawn[colour] = coll.get_transform().transform_path(path).vertices

    def rgb(cls):
        import matplotlib.colors

        return tuple(np.round(matplotlib.colors.to_rgb(figures.TRAFFIC_COLOURS[cls]), 3))

    east, west, north = drawn[rgb("low")], drawn[rgb("heavy")], drawn[rgb("average")]
    gap = figures.DIRECTION_GAP_PT * fig.dpi / 72.0
    assert np.ptp(east[:, 1]) < 1e-9 and np.ptp(west[:, 1]) < 1e-9  # still straight
    assert west[0, 1] - east[0, 1] == pytest.approx(gap)  # eastbound below, westbound above
    centre = ax.transData.transform([[24.940, 60.165]])[0, 1]
    assert east[0, 1] == pytest.approx(centre - gap / 2)
    np.testing.assert_allclose(north, ax.transData.transform([[24.944, 60.165],
                                                              [24.944, 60.167]]))


@pytest.mark.parametrize(("r", "shown"), [
    (-0.0004, "0%"), (0.0004, "0%"), (-0.04, "0%"), (0.0, "0%"), (-0.0, "0%"),
    (0.4, "+0.4%"), (0.004 * 100, "+0.4%"), (-0.3, "-0.3%"), (0.96, "+1%"), (-12.3, "-12%"),
    (10.6, "+11%"), (float("nan"), "")])
def test_relative_differences_never_read_minus_zero(r, shown):
    from vpcro.study.report.figures import _signed_pct

    assert _signed_pct(r) == shown


@pytest.mark.parametrize("seed", range(5))
def test_box_statistics_from_a_histogram_match_the_savings(seed):
    """Quartiles within one bin of numpy's on the raw savings; whiskers where ``Axes.boxplot``
    puts them on the raw savings, to a bin."""
    from vpcro.study.report.figures import _saving_stats

    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 20_000))
    savings = np.clip(rng.gamma(shape=1.0 + seed, scale=2.0, size=n), 0.0, 100.0)
    if seed == 0:  # coarse: whole percents, so many savings share a bin
        savings = np.round(savings)
    got = _saving_stats(np.bincount(saving_bins(savings), minlength=SAVING_BINS))
    q1, med, q3 = np.percentile(savings, [25, 50, 75])
    for key, want in (("q1", q1), ("med", med), ("q3", q3)):
        assert abs(got[key] - want) <= SAVING_BIN_PCT + 1e-12, key
    iqr = q3 - q1
    lo = savings[savings >= q1 - 1.5 * iqr].min()
    hi = savings[savings <= q3 + 1.5 * iqr].max()
    assert abs(got["whislo"] - lo) <= SAVING_BIN_PCT + 1e-9
    assert abs(got["whishi"] - hi) <= SAVING_BIN_PCT + 1e-9
    assert got["whislo"] <= got["q1"] <= got["med"] <= got["q3"] <= got["whishi"] <= got["max"]
    assert savings.max() <= got["max"] <= savings.max() + SAVING_BIN_PCT


def test_box_statistics_of_an_empty_or_single_bin_histogram():
    from vpcro.study.report.figures import _saving_stats

    assert _saving_stats(np.zeros(SAVING_BINS, dtype=np.int64)) is None
    one = np.zeros(SAVING_BINS, dtype=np.int64)
    one[500] = 7  # every saving 5.00-5.01 %
    got = _saving_stats(one)
    for key in ("q1", "med", "q3", "whislo", "whishi", "max"):
        assert 5.0 - 1e-9 <= got[key] <= 5.01 + 1e-9, key
    last = np.zeros(SAVING_BINS, dtype=np.int64)
    last[-1] = 1  # a saving of 100 %
    assert _saving_stats(last)["max"] == pytest.approx(100.0)


def test_the_figures_read_no_pair_rows():
    """At scale a study keeps no per-pair columns: the figures draw from the summary and the
    savings histograms only."""
    text = (Path(report.__file__).parent / "figures.py").read_text(encoding="utf-8")
    assert "case_rows" not in text and ".pairs" not in text


def test_savings_figures_are_drawn_without_pairs(tmp_path):
    result = _result(samples=())
    with pytest.raises(vpcro.VpcroError):
        result.pairs  # noqa: B018  (a study at scale keeps none)
    figures = report.write_figures(result, tmp_path)
    for name in ("savings_vs_distance", "savings_vs_time", "travel_time"):
        assert mpl_image.imread(figures[name]).ndim == 3, name


def test_savings_boxes_come_from_the_histograms_and_the_summary():
    from vpcro.study.report import figures

    result = _result(samples=())
    with figures._style():
        fig = figures._fig_savings(result, "distance")
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_xticklabels()][0] == "CV"
    (counts,) = ax.child_axes  # the pairs behind each box, along the top
    texts = [t.get_text() for t in counts.get_xticklabels()]
    assert texts[0] == f"n = 1\n({CHANGED['CV']:.0f}%)"
    # The maximum marker is the summary's exact maximum, one per case with changed pairs.
    (top,) = [line for line in ax.get_lines() if line.get_marker() == "v"]
    np.testing.assert_allclose(top.get_ydata(), [27.8] * len(result.cases))
    means = [line for line in ax.get_lines() if line.get_marker() == "D"]
    assert [float(m.get_ydata()[0]) for m in means] == [6.4] * len(result.cases)


def _text_extents(fig, ax):
    renderer = fig.canvas.get_renderer()
    return [t.get_window_extent(renderer) for t in ax.texts]


def test_route_breakdown_axis_ends_at_the_longest_route_with_its_labels_beside_it(tmp_path):
    from vpcro.study.report import figures

    result = _result()
    sample = result.samples["phev_soc"]
    with figures._style():
        fig = figures._fig_map(result, sample)
        fig.canvas.draw()
    bx = fig.axes[-1]
    longest = max(r.distance_mi for r in sample.routes.values())
    assert bx.get_xlim() == pytest.approx((0.0, longest))
    assert all(0.0 <= t <= longest + 1e-12 for t in bx.get_xticks()
               if bx.get_xlim()[0] <= t <= bx.get_xlim()[1])
    box = bx.get_window_extent()
    page = fig.bbox
    labels = _text_extents(fig, bx)
    assert len(labels) == len(sample.routes)
    for ext in labels:  # right of the data area, inside the saved page, not on each other
        assert ext.x0 >= box.x1 and ext.x1 <= page.x1 and ext.y0 >= page.y0
    for a, b in itertools.combinations(labels, 2):
        assert not a.overlaps(b)


def test_travel_time_dots_sit_on_an_axis_around_the_times():
    from vpcro.study.report import figures

    result = _result(samples=())
    with figures._style():
        fig = figures._fig_travel_time(result)
        fig.canvas.draw()
    top, table, bottom = fig.axes
    lo, hi = top.get_ylim()
    assert lo > 0.5 * 60 * 0.035  # not from zero: 2.1-2.4 min apart shows
    assert lo < 60 * 0.035 and hi > 60 * 0.040
    assert not any(p.get_height() for p in top.patches)  # dots, not bars
    # Every time written once, horizontally, and no two values on each other.
    values = list(table.texts)
    assert len(values) == len(STRATEGIES) * len(result.cases)
    assert {t.get_rotation() for t in values} == {0.0}
    assert {t.get_text() for t in values} == {"2.40", "2.10", "2.22"}
    extents = _text_extents(fig, table)
    for a, b in itertools.combinations(extents, 2):
        assert not a.overlaps(b)
    labels = {t.get_text() for t in bottom.texts}
    assert not any(s.startswith(("+0%", "-0%")) for s in labels)


def test_findings_come_first_and_provenance_after(rendered):
    """The first section is the headline numbers beside the paper's; the network, vehicles and
    definitions come after every result."""
    _, _, _, md, page = rendered
    heads = re.findall(r"^## (.*)$", md, flags=re.MULTILINE)
    assert heads[0] == "At a glance"
    results = next(i for i, h in enumerate(heads) if h.startswith("The paper"))
    for provenance in ("Network and provenance", "Vehicles and prices", "Definitions"):
        assert heads.index(provenance) > results
    glance = md[md.index("## At a glance"):md.index("## ", md.index("## At a glance") + 3)]
    assert "| finding | paper (Shanghai) | measured here |" in glance
    assert f"| CV: pairs changed, against shortest distance | 81% | {CHANGED['CV']:.1f}% |" \
        in glance
    assert f"| CV: pairs changed, against shortest time | 45% | {CHANGED['CV'] / 2:.1f}% |" \
        in glance
    assert f"SOC 90% → 40% | 10% | {SOC_CHANGED_40:.1f}% |" in glance
    assert "simulated, not measured" in glance  # the caveat before any number it qualifies


def test_beside_the_paper_says_how_to_run_the_adoption_study_without_one(rendered):
    _, _, _, md, page = rendered
    assert "### Many drivers at once: the adoption study" in md
    for text in (md, page):
        assert "vpcro study adoption --out DIR" in text and "vpcro study --adoption DIR" in text


def test_beside_the_paper_shows_the_adoption_studys_levels_when_given_one(tmp_path):
    from test_adoption_report import make_summary

    result = _result(samples=())
    result.adoption = make_summary(result.net)
    md = report.render_markdown(result, {})
    section = md[md.index("### Many drivers at once"):]
    assert "vpcro study adoption --out DIR" not in section
    lines = section.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("| level | adopters"))
    rows = [[c.strip() for c in line.strip("|").split(" | ")]
            for line in lines[start + 2:] if line.startswith("|")]
    levels = result.adoption["per_level"]
    assert [r[0] for r in rows[:len(levels)]] == [f"{e['level']:g}%" for e in levels]
    for row, e in zip(rows, levels):
        s = e["adopter_savings"]
        if e["adopters"]["trips"]:
            assert row[2:5] == [f"{s['pct']:.1f}%", f"{s['fixed_traffic_pct']:.1f}%",
                                f"{s['survives_pct']:.1f}%"]
        assert row[6] == str(len(e["changed_segments"]))
        assert row[8] == ("yes" if e["converged"] else "no")
    assert "noise floor" in section
    assert "Many drivers at once" in report.render_html(result, {})
