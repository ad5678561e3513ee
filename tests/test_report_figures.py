"""The report's figures read at a glance: labels that do not run into each other, boxes that
are not pressed flat, one unit per axis, and maps that show the trip and every route of it.

Each figure is drawn from a hand-made ``StudyResult`` (``test_report._result``) and measured
with matplotlib's own renderer: the pixels its texts, bars and lines take."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from test_report import _result, _route

import vpcro
from vpcro.core.network import build_network
from vpcro.study.cases import Case
from vpcro.study.results import SAVING_BINS, saving_bins
from vpcro.study.samples import make_sample
from vpcro.study.summary import ChangedRoutes

figures = pytest.importorskip("vpcro.study.report.figures")

#: Eight cases as the default study has them, with the changed pairs of a study of Porto all
#: roads from 30 origins (of 1,532,820 pairs per case).
EIGHT = (("CV", 0.9, 1_210_763), ("HEV", 0.9, 442_995), ("PHEV20", 0.9, 334_701),
         ("PHEV20", 0.6, 342_925), ("PHEV20", 0.4, 404_195), ("PHEV40", 0.9, 271_507),
         ("PHEV60", 0.9, 128_502), ("BEV100", 0.9, 328_775))
PAIRS = 1_532_820


def _eight_cases(*, cv_time_pct: float = 48.2):
    """A result of eight cases: the CV's savings 3-12 %, every other case's 0.3-1.5 %, as on
    Porto's main roads; the CV's share changed against the shortest time near the paper's 45 %."""
    base = _result(samples=())
    lib = vpcro.load_vehicles()
    cases = [Case(lib[name], soc) for name, soc, _ in EIGHT]
    template = next(iter(base.summary.vehicles["CV"].values()))
    rng = np.random.default_rng(7)
    vehicles: dict = {}
    hist = []
    for c, (_, soc, pairs) in zip(cases, EIGHT):
        lo, hi = (3.0, 12.0) if c.vehicle.name == "CV" else (0.3, 1.5)
        savings = rng.uniform(lo, hi, 2000)
        hist.append(np.bincount(saving_bins(savings), minlength=SAVING_BINS))
        changed = 100.0 * pairs / PAIRS
        dist = ChangedRoutes(changed_pct=changed, changed_pairs=pairs,
                             avg_saving_pct=float(savings.mean()),
                             max_saving_pct=float(savings.max()))
        time_pct = cv_time_pct if c.vehicle.name == "CV" else 72.9
        vehicles.setdefault(c.vehicle.name, {})[soc] = dataclasses.replace(
            template, label=c.label, vs_shortest_distance=dist,
            vs_shortest_time=dataclasses.replace(dist, changed_pct=time_pct))
    summary = dataclasses.replace(base.summary, vehicles=vehicles)
    counts = {other: np.stack(hist) for other in ("distance", "time")}
    return dataclasses.replace(base, cases=cases, summary=summary, saving_counts=counts,
                               reach=())


def _drawn(make):
    with figures._style():
        fig = make()
        fig.canvas.draw()
    return fig, fig.canvas.get_renderer()


def _overlapping(boxes) -> list:
    return [(a, b) for a, b in itertools.combinations(boxes, 2) if a.overlaps(b)]


@pytest.mark.parametrize("other", ["distance", "time"])
def test_savings_pair_counts_stay_apart_and_every_box_shows(other):
    result = _eight_cases()
    fig, renderer = _drawn(lambda: figures._fig_savings(result, other))
    ax = fig.axes[0]
    labels = [t for a in (ax, *ax.child_axes) for t in a.get_xticklabels()
              if t.get_visible() and t.get_text()]
    counts = [t for t in labels if "n = " in t.get_text()]
    assert len(counts) == len(result.cases)  # every case's pair count is written
    extents = [t.get_window_extent(renderer) for t in labels]
    assert not _overlapping(extents), "tick labels run into each other"
    # Every box at least a tenth of the axis high: the others' 0.3-1.5 % boxes are not pressed
    # into the bottom of an axis made for the CV's 3-12 %.
    boxes = [p for p in ax.patches if type(p).__name__ == "PathPatch"]
    assert len(boxes) == len(result.cases)
    height = ax.get_window_extent(renderer).height
    for box in boxes:
        assert box.get_window_extent(renderer).height >= 0.1 * height


def test_changed_routes_has_one_unit_per_axis_and_the_paper_covers_no_label():
    """The CV's share against the shortest time (48.2 %) next to the paper's 45 %: the
    paper's mark is not drawn over the measured share's label, and the shares of pairs and
    the savings (percent of cost) are on axes of their own."""
    result = _eight_cases(cv_time_pct=48.2)
    fig, renderer = _drawn(lambda: figures._fig_changed_routes(result))
    import matplotlib.colors

    grey = matplotlib.colors.to_rgb(figures.PAPER_COLOUR)
    shares = savings = 0
    for ax in fig.axes:
        bars = [p for p in ax.patches if p.get_height() > 0]
        markers = [line for line in ax.get_lines() if line.get_marker() in ("D", "^")]
        assert not (bars and markers), f"{ax.get_ylabel()!r} holds shares and savings"
        if bars:
            shares += 1
            assert "% of pairs" in ax.get_ylabel()
        if markers:
            savings += 1
            assert "% of cost" in ax.get_ylabel()
        paper = [p.get_window_extent(renderer) for p in ax.patches
                 if matplotlib.colors.to_rgb(p.get_facecolor()) == grey]
        paper += [line.get_window_extent(renderer) for line in ax.get_lines()
                  if matplotlib.colors.to_rgb(line.get_color()) == grey]
        texts = [t.get_window_extent(renderer) for t in ax.texts]
        for t in texts:
            assert not any(t.overlaps(p) for p in paper), "a label under the paper's mark"
        assert not _overlapping(texts), "value labels run into each other"
    assert shares == 2 and savings == 2


def _big_grid(n: int = 12):
    """An ``n`` x ``n`` street grid, 0.002 degrees apart, every street two-way."""
    ids = [f"{r}_{c}" for r in range(n) for c in range(n)]
    lon = [-8.6 + 0.002 * (i % n) for i in range(n * n)]
    lat = [41.15 + 0.002 * (i // n) for i in range(n * n)]
    tail, head, length, traffic = [], [], [], []
    for i in range(n * n):
        r, c = divmod(i, n)
        for j in ([i + 1] if c + 1 < n else []) + ([i + n] if r + 1 < n else []):
            for a, b in ((i, j), (j, i)):
                tail.append(a)
                head.append(b)
                length.append(0.1)
                traffic.append((a + b) % 3)
    return build_network(ids, lon, lat, tail=tail, head=head, length_mi=length, traffic=traffic)


def test_map_zooms_to_the_trip_and_draws_each_route_beside_the_others():
    """A trip across three blocks in the corner of a twelve-block grid: the map shows the trip,
    not the whole grid, and where the routes share a street each is drawn beside the other,
    not under it."""
    net = _big_grid()
    lib = vpcro.load_vehicles()
    routes = {
        "shortest distance": _route(net, ["0_0", "0_1", "0_2", "0_3", "1_3"], lib["CV"], 0.9,
                                    "distance"),
        "CV least cost": _route(net, ["0_0", "0_1", "1_1", "1_2", "1_3"], lib["CV"], 0.9),
        "HEV least cost": _route(net, ["0_0", "0_1", "0_2", "1_2", "1_3"], lib["HEV"], 0.9)}
    sample = make_sample("A trip", routes, origin="0_0", destination="1_3")
    result = dataclasses.replace(_result(samples=()), net=net)
    fig, renderer = _drawn(lambda: figures._fig_map(result, sample))
    ax = fig.axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    points = np.vstack([np.asarray(r.geometry(), dtype=float)[:, :2] for r in routes.values()])
    assert x0 < points[:, 0].min() and points[:, 0].max() < x1
    assert y0 < points[:, 1].min() and points[:, 1].max() < y1
    # Zoomed: the trip spans 3 of the grid's 11 blocks across.
    assert x1 - x0 < 0.5 * (np.ptp(net.lon)) and y1 - y0 < 0.5 * (np.ptp(net.lat))
    import matplotlib.colors

    colours = figures._route_colours(routes)
    drawn = {}
    for label in routes:
        want = matplotlib.colors.to_rgb(colours[label])
        (line,) = [line for line in ax.get_lines() if line.get_xydata().shape[0] > 1
                   and matplotlib.colors.to_rgb(line.get_color()) == want]
        drawn[label] = (line.get_transform().transform_path(line.get_path()).vertices,
                        line.get_linewidth() * fig.dpi / 72.0)
    # All three share the first street (0_0 to 0_1): there each is at least a line's width
    # from the others, so none covers another.
    for (a, (pa, wa)), (b, (pb, wb)) in itertools.combinations(drawn.items(), 2):
        gap = float(np.hypot(*(pa[0] - pb[0])))
        assert gap >= 0.9 * max(wa, wb), f"{a} and {b} drawn over each other"
