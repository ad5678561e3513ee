"""The report's figures: the counterparts of the paper's Section 4 figures, as PNG files.

Figures are drawn with matplotlib's object-oriented API on the Agg canvas (no pyplot, no global
backend switch) under matplotlib's default style, and saved without a ``Software`` tag, so the same
result gives byte-identical PNG files with the same matplotlib and fonts.
"""

from __future__ import annotations

import math
from concurrent.futures import Executor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from ...core.traffic import CLASSES, DRIVE_CYCLES, METRES_PER_MILE, SPEED_MPH
from ...core.vocabulary import STRATEGY_LABELS
from ..cases import BASELINES, STRATEGIES, Case, reference_cases
from ..results import SAVING_BIN_PCT, SAVING_BINS, Sample, StudyResult
from ..run import StudyPool
from .numbers import fixed, minutes, number
from .prose import toll_label, traffic_word

if TYPE_CHECKING:
    from ...core.results import Route

__all__ = ["FIGURES", "MAP_SAMPLES", "write_figures"]

DPI = 120

#: Figure names (file stem) in report order.
FIGURES: tuple[str, ...] = ("changed_routes", "savings_vs_distance", "savings_vs_time",
                            "traffic_composition", "travel_time", "map_cv_hev", "map_phev_soc")
#: The figure of a study with value-of-time levels (``has_figure``), after the savings ones.
LEVEL_FIGURE = "value_of_time"
_ORDER = (*FIGURES[:3], LEVEL_FIGURE, *FIGURES[3:])

#: The sample each map figure draws (``StudyResult.samples`` key).
MAP_SAMPLES = {"map_cv_hev": "cv_hev", "map_phev_soc": "phev_soc"}

STRATEGY_COLOURS = {"distance": "#1f5fbf", "time": "#8e44ad", "cost": "#222222"}
TRAFFIC_COLOURS = {"low": "#2e9e44", "average": "#f0a202", "heavy": "#d62728"}
#: Route colours on the maps after the strategy ones: none of them is a traffic colour.
ROUTE_COLOURS = ("#222222", "#d81b9a", "#00a0b0", "#7f5a2b", "#555555")
PAPER_COLOUR = "#888888"
#: The map's network lines (points), and how far apart the two directions of a two-way road are
#: drawn, centre to centre: a little more than a line, so each direction's colour shows.
NETWORK_LINE_PT = 0.9
DIRECTION_GAP_PT = 1.7
_LABEL_BOX = {"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 0.6}


def _node_index(net, node_id: Any) -> int:
    """``net.node_index``, also for a numpy scalar id (as read back from a pairs column)."""
    if isinstance(node_id, np.generic):
        node_id = node_id.item()
    return net.node_index(node_id)


def _saving_stats(counts: np.ndarray, bin_pct: float = SAVING_BIN_PCT) -> dict[str, float] | None:
    """A box plot's statistics from a histogram of savings (``bin_pct`` wide bins from 0).

    Quartiles are read off the histogram with the savings spread evenly within their bin, so
    they are exact to a bin's width; each whisker ends at the centre of the furthest non-empty
    bin within 1.5 box heights of the box (``Axes.bxp``'s rule on the raw savings).

    Parameters
    ----------
    counts : numpy.ndarray
        Count per bin.
    bin_pct : float
        The bins' width, in percent.

    Returns
    -------
    dict of str to float or None
        ``q1``, ``med``, ``q3``, ``whislo``, ``whishi`` and ``max`` (the top of the highest
        non-empty bin), in percent; None when every bin is empty.
    """
    counts = np.asarray(counts, dtype=np.float64)
    total = float(counts.sum())
    if not total > 0:
        return None
    upper = np.cumsum(counts)  # savings up to the top of each bin
    lower = upper - counts

    def quantile(p: float) -> float:
        rank = p * total
        i = min(int(np.searchsorted(upper, rank, side="left")), len(counts) - 1)
        inside = (rank - lower[i]) / counts[i] if counts[i] else 0.0
        return (i + float(np.clip(inside, 0.0, 1.0))) * bin_pct

    q1, med, q3 = quantile(0.25), quantile(0.5), quantile(0.75)
    iqr = q3 - q1
    filled = np.flatnonzero(counts)
    centres = (filled + 0.5) * bin_pct
    low = centres[centres >= q1 - 1.5 * iqr]
    high = centres[centres <= q3 + 1.5 * iqr]
    return {"q1": q1, "med": med, "q3": q3,
            # A whisker never inside the box (a box within one bin has its bin's centre there).
            "whislo": min(float(low[0]) if len(low) else q1, q1),
            "whishi": max(float(high[-1]) if len(high) else q3, q3),
            "max": float(filled[-1] + 1) * bin_pct}


def _style():
    """matplotlib's default style (whatever the user's rc says) plus deterministic output."""
    import matplotlib
    import matplotlib.style

    class _Ctx:
        def __enter__(self):
            self._style = matplotlib.style.context("default")
            self._style.__enter__()
            self._rc = matplotlib.rc_context({"svg.hashsalt": "vpcro", "font.size": 9.0,
                                              "axes.titlesize": 10.5, "axes.labelsize": 9.0,
                                              "legend.fontsize": 8.0, "figure.dpi": DPI,
                                              "savefig.dpi": DPI, "axes.axisbelow": True})
            self._rc.__enter__()
            return self

        def __exit__(self, *exc):
            self._rc.__exit__(*exc)
            self._style.__exit__(*exc)
            return False

    return _Ctx()


def _new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, format="png", dpi=DPI, metadata={"Software": None}, facecolor="white")
    return path


def write_figures(result: StudyResult, folder: str | Path, *,
                  progress: Callable[[int, int], None] | None = None,
                  pool: Executor | None = None) -> dict[str, Path]:
    """Draw the report's figures into ``folder`` as PNG files.

    Parameters
    ----------
    result : StudyResult
        The study.
    folder : str or Path
        Created if needed.
    progress : callable, optional
        Called with (figures drawn, figures to draw) before the first and after each.
    pool : Executor, optional
        Processes to draw the figures in, side by side (the study's workers); each figure is
        the same whichever process draws it.

    Returns
    -------
    dict of str to Path
        Figure name (``FIGURES``, and ``LEVEL_FIGURE`` with value-of-time levels) -> its file,
        in report order. A map whose sample is missing
        from ``result.samples`` is not drawn (the report says so).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    names = [name for name in _ORDER if has_figure(result, name)]
    if progress:
        progress(0, len(names))
    if pool is None:
        paths = {}
        for done, name in enumerate(names, start=1):
            paths[name] = draw_figure(result, name, folder)
            if progress:
                progress(done, len(names))
    else:
        # The maps take longest: first, so that the others fill in beside them.
        order = sorted(names, key=lambda name: name not in MAP_SAMPLES)
        # Sent once where the pool can hold it for its workers (a Dask cluster's), not with
        # each figure.
        shared = pool.share(result) if isinstance(pool, StudyPool) else result
        tasks = {name: (draw_figure, (shared, name, folder)) for name in order}
        # A study pool draws a figure again when the worker drawing it dies.
        drawn = pool.completed(tasks) if isinstance(pool, StudyPool) else _completed(pool, tasks)
        paths = {}
        for done, (name, path) in enumerate(drawn, start=1):
            paths[name] = path
            if progress:
                progress(done, len(names))
    return {name: paths[name] for name in names}


def _completed(pool: Executor, tasks: dict) -> Iterator[tuple[str, Path]]:
    futures = {pool.submit(fn, *args): name for name, (fn, args) in tasks.items()}
    for future in as_completed(futures):
        yield futures[future], future.result()


def has_figure(result: StudyResult, name: str) -> bool:
    """Whether the report has figure ``name``: a map only with its sample, the value-of-time
    curves only when the study has value-of-time levels."""
    if name in MAP_SAMPLES:
        return _map_sample(result, name) is not None
    if name == LEVEL_FIGURE:
        return bool(result.summary.values_of_time)
    return True


def _map_sample(result: StudyResult, name: str) -> Sample | None:
    sample = result.samples.get(MAP_SAMPLES[name])
    return sample if sample is not None and sample.routes else None


def draw_figure(result: StudyResult, name: str, folder: str | Path) -> Path:
    """Draw one of the report's figures (``FIGURES``) into ``folder``, as ``{name}.png``."""
    drawings: dict[str, Callable[[], Any]] = {
        "changed_routes": lambda: _fig_changed_routes(result),
        **{f"savings_vs_{other}": (lambda other=other: _fig_savings(result, other))
           for other in BASELINES},
        LEVEL_FIGURE: lambda: _fig_value_of_time(result),
        "traffic_composition": lambda: _fig_traffic_composition(result),
        "travel_time": lambda: _fig_travel_time(result),
        **{map_name: (lambda map_name=map_name: _fig_map(result, _map_sample(result, map_name)))
           for map_name in MAP_SAMPLES}}
    with _style():
        return _save(drawings[name](), Path(folder) / f"{name}.png")


def _case_axis(ax, result: StudyResult, x: np.ndarray, extra: Sequence[str] | None = None) -> None:
    labels = [c.label.replace(" @ ", "\n@ ") for c in result.cases]
    if extra is not None:
        labels = [f"{a}\n{b}" for a, b in zip(labels, extra)]
    ax.set_xticks(x, labels)
    ax.set_xlim(-0.6, len(result.cases) - 0.4)


#: Where a case's bars sit on its tick: the measured share left, the paper's narrower one right.
_MEASURED_AT, _MEASURED_WIDTH = -0.12, 0.5
_PAPER_AT, _PAPER_WIDTH = 0.27, 0.24


def _fig_changed_routes(result: StudyResult):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cases = result.cases
    n = len(cases)
    x = np.arange(n)
    paper = result.summary.paper
    refs = set(reference_cases(cases).values())
    fig = _new_figure(max(7.5, 1.0 * n + 2.5), 10.0)
    # Per baseline, the share of pairs (% of pairs) above and the savings (% of cost) below:
    # one unit per axis.
    axes = fig.subplots(4, 1, height_ratios=[3.0, 2.0, 3.0, 2.0])
    for k, other in enumerate(BASELINES):
        ax, sx = axes[2 * k], axes[2 * k + 1]
        m = [result.summary.for_case(c).vs(other) for c in cases]
        changed = np.array([number(v.changed_pct) for v in m])
        avg = np.array([number(v.avg_saving_pct) for v in m])
        mx = np.array([number(v.max_saving_pct) for v in m])
        colour = STRATEGY_COLOURS[other]
        bars = ax.bar(x + _MEASURED_AT, np.nan_to_num(changed), width=_MEASURED_WIDTH,
                      color=colour, alpha=0.85, zorder=2)
        for b, v in zip(bars, changed):
            if math.isfinite(v):
                ax.annotate(f"{v:.0f}%", (b.get_x() + b.get_width() / 2, v), xytext=(0, 2),
                            textcoords="offset points", ha="center", va="bottom", fontsize=7.5,
                            color=colour, fontweight="bold")
        # The paper's changed share beside the cases it speaks of (each vehicle's top SOC), a
        # bar of its own so that neither covers the other's label.
        for i, c in enumerate(cases):
            if i not in refs:
                continue
            v = number(paper.changed_pct(other, c.vehicle))
            if math.isfinite(v):
                (b,) = ax.bar([x[i] + _PAPER_AT], [v], width=_PAPER_WIDTH, color=PAPER_COLOUR,
                              alpha=0.55, zorder=2)
                ax.annotate(f"{v:.0f}", (x[i] + _PAPER_AT, v), xytext=(0, 2),
                            textcoords="offset points", ha="center", va="bottom", fontsize=6.5,
                            color="#555555")
        ax.set_ylim(0, 112)
        ax.set_yticks([0, 20, 40, 60, 80, 100])
        ax.set_ylabel("pairs changed\n(% of pairs)")
        ax.set_title(f"Least cost against the {STRATEGY_LABELS[other]} route", loc="left")
        ax.grid(axis="y", color="#dddddd", lw=0.6)
        _case_axis(ax, result, x)
        ax.tick_params(axis="x", labelbottom=False)

        sx.plot(x, avg, ls="none", marker="D", ms=6.5, mfc="white", mec="black", mew=1.3,
                zorder=4)
        sx.plot(x, mx, ls="none", marker="^", ms=8, mfc="black", mec="black", zorder=4)
        # The average's value left of its marker, the maximum's right: apart however close.
        for xi, a, b in zip(x, avg, mx):
            for v, dx, ha in ((a, -7, "right"), (b, 7, "left")):
                if math.isfinite(v):
                    sx.annotate(f"{v:.1f}", (xi, v), xytext=(dx, -3), textcoords="offset points",
                                ha=ha, fontsize=7, bbox=_LABEL_BOX)
        finite = [v for v in (*avg, *mx) if math.isfinite(v)]
        top = max(1.0, max(finite, default=1.0)) * 1.25
        sx.set_ylim(-0.08 * top, top)  # a saving near 0 drawn whole, above the axis' edge
        sx.set_ylabel("saving\n(% of cost)")
        sx.grid(axis="y", color="#dddddd", lw=0.6)
        _case_axis(sx, result, x)
    handles = [Patch(color=STRATEGY_COLOURS["distance"], alpha=0.85,
                     label="pairs changed vs shortest distance (% of pairs)"),
               Patch(color=STRATEGY_COLOURS["time"], alpha=0.85,
                     label="pairs changed vs shortest time (% of pairs)"),
               Patch(color=PAPER_COLOUR, alpha=0.55, label="paper: pairs changed (% of pairs)"),
               Line2D([], [], ls="none", marker="D", mfc="white", mec="black", mew=1.3,
                      label="average saving on changed pairs (% of cost)"),
               Line2D([], [], ls="none", marker="^", mfc="black", mec="black", ms=8,
                      label="maximum saving (% of cost)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)
    fig.suptitle("Pairs whose least-cost route is strictly cheaper, and the savings",
                 fontweight="bold")
    return fig


#: The savings axis' lowest value (%): half a histogram bin, where the first bin's quartiles
#: sit, so that a log axis has a floor.
_SAVING_FLOOR_PCT = SAVING_BIN_PCT / 2.0


def _fig_savings(result: StudyResult, other: str):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    cases = result.cases
    n = len(cases)
    # The savings histograms, not the pairs: a study at scale keeps no per-pair savings.
    hist = result.saving_counts.get(other)
    if hist is None or len(hist) != n:
        hist = np.zeros((n, SAVING_BINS), dtype=np.int64)
    m = [result.summary.for_case(c).vs(other) for c in cases]
    fig = _new_figure(max(7.5, 1.0 * n + 2.5), 5.2)
    ax = fig.subplots()
    colour = STRATEGY_COLOURS[other]
    x = np.arange(n)
    stats, at = [], []
    for i in range(n):
        st = _saving_stats(hist[i])
        if st is None:
            continue
        top = number(m[i].max_saving_pct)
        st["max"] = top if math.isfinite(top) else st["max"]  # the summary's is exact
        st["mean"] = number(m[i].avg_saving_pct)
        st["fliers"] = []
        # A log axis has no zero: the first bin's quartiles sit at its floor.
        for key in ("q1", "med", "q3", "whislo", "whishi", "max", "mean"):
            if math.isfinite(st[key]):
                st[key] = max(st[key], _SAVING_FLOOR_PCT)
        stats.append(st)
        at.append(i)
    # Logarithmic: one case's savings (the CV's, mostly) are often ten times the others', whose
    # boxes a linear axis would press into its bottom few percent.
    ax.set_yscale("log")
    if stats:
        bp = ax.bxp(stats, positions=[x[i] for i in at], widths=0.55, patch_artist=True,
                    showmeans=True, showfliers=False, manage_ticks=False,
                    medianprops={"color": "black", "lw": 1.4},
                    meanprops={"marker": "D", "mfc": "white", "mec": "black", "ms": 5},
                    whiskerprops={"color": colour}, capprops={"color": colour})
        for box in bp["boxes"]:
            box.set_facecolor(colour)
            box.set_alpha(0.45)
            box.set_edgecolor(colour)
        ax.plot([x[i] for i in at], [st["max"] for st in stats], ls="none", marker="v", ms=5,
                mfc=colour, mec=colour, zorder=4)
    for i in range(n):
        if i not in at:  # a result made without the histograms should not claim no pairs
            why = "no savings\nhistogram" if m[i].changed_pairs else "no changed\npairs"
            ax.text(x[i], 0.04, why, ha="center", va="bottom", fontsize=7.5, color="#555555",
                    transform=ax.get_xaxis_transform())
    top = max((st["max"] for st in stats), default=1.0)
    low = min((st["whislo"] for st in stats), default=0.1)
    ax.set_ylim(max(_SAVING_FLOOR_PCT, low / 1.6), max(1.0, top) * 1.6)
    ax.yaxis.set_major_locator(LogLocator(base=10.0))
    ax.yaxis.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    _case_axis(ax, result, x)
    # The pairs each box is drawn from, on a row of their own along the top: under the case
    # names they ran into each other.
    counts = ax.secondary_xaxis("top")
    labels = []
    for v in m:
        share = number(v.changed_pct)
        labels.append(f"n = {v.changed_pairs:,}" + (f"\n({share:.0f}%)" if math.isfinite(share)
                                                    else ""))
    counts.set_xticks(x, labels)
    counts.tick_params(axis="x", length=0, labelsize=7.5, colors="#333333")
    ax.set_ylabel("cost saving of the least-cost route (%, log scale)")
    ax.grid(axis="y", which="major", color="#dddddd", lw=0.6)
    ax.grid(axis="y", which="minor", color="#f0f0f0", lw=0.5)
    fig.legend(handles=[Patch(facecolor=colour, alpha=0.45, edgecolor=colour,
                              label="middle half of the savings (box), median (line)"),
                        Line2D([], [], color=colour,
                               label="whiskers: furthest within 1.5 x box height"),
                        Line2D([], [], ls="none", marker="D", mfc="white", mec="black", ms=5,
                               label="mean saving"),
                        Line2D([], [], ls="none", marker="v", ms=5, mfc=colour, mec=colour,
                               label="maximum saving")],
               # One row where the figure is wide enough for it (eight cases and more).
               loc="outside lower center", ncol=4 if n >= 8 else 2, frameon=False)
    fig.suptitle(f"Savings of the least-cost route over the {STRATEGY_LABELS[other]} route",
                 fontweight="bold")
    ax.set_title("on the pairs where it is strictly cheaper; n = pairs changed (share of pairs); "
                 f"quartiles to {SAVING_BIN_PCT:g}%", loc="left", fontsize=9)
    return fig


def _fig_value_of_time(result: StudyResult):
    """One curve per powertrain (each vehicle at its highest SOC): the share of pairs whose
    least-generalized-cost route is changed against the fastest route, against the value of
    time; estimated points (a plug-in hybrid's sample) hollow; the paper's shares at $0 in
    grey."""
    cases = result.cases
    s = result.summary
    levels = list(s.values_of_time)
    fig = _new_figure(7.5, 4.6)
    ax = fig.subplots()
    tolled = result.tolls.summary if tolls_curves(result) else None
    for k, i in enumerate(reference_cases(cases).values()):
        c = cases[i]
        studies = [(s, "-", c.label)]
        other = tolled.vehicles.get(c.vehicle.name, {}).get(c.soc) if tolled else None
        if other is not None:
            studies.append((tolled, "--", None))
        for study, style, label in studies:
            shares = study.for_case(c).value_of_time
            at = [v for v in levels if f"{v:g}" in shares]
            y = [number(shares[f"{v:g}"]["changed_pct"]) for v in at]
            exact = [bool(shares[f"{v:g}"]["exact"]) for v in at]
            line, = ax.plot(at, y, style, color=f"C{k % 10}", label=label, lw=1.6)
            for v, yy, ok in zip(at, y, exact):
                ax.plot([v], [yy], "o", color=line.get_color(),
                        markerfacecolor=line.get_color() if ok else "white", ms=5)
    if tolled is not None:
        # The line styles' key, in the legend after the powertrains.
        for style, rate in (("-", s.prices.toll_rate_usd_per_mi),
                            ("--", result.tolls.rate)):
            ax.plot([], [], style, color="#555555", lw=1.6, label=toll_label(rate))
    paper = s.paper
    for group, share in paper.vs_shortest_time_changed_pct.items():
        ax.plot([min(levels)], [share], marker="_", ms=18, mew=2.5, color=PAPER_COLOUR,
                ls="none")
        # Left of $0/h, clear of the curves.
        ax.annotate(f"paper, {group}: {share:.0f}%", (min(levels), share), xytext=(-10, 0),
                    textcoords="offset points", va="center", ha="right", color=PAPER_COLOUR,
                    fontsize=8)
    ax.set_xlabel("value of time ($/h)")
    ax.set_ylabel("pairs changed vs the shortest-time route (%)")
    ax.set_ylim(0, 100)
    span = max(max(levels) - min(levels), 1.0)
    ax.set_xlim(min(levels) - 0.3 * span, max(levels) + 0.03 * span)
    ax.set_xticks(levels)
    ax.grid(True, color="#dddddd", lw=0.6)
    ax.legend(loc="upper right", ncols=2)
    ax.set_title("Least generalized cost (money + value of time x hours) against the fastest "
                 "route")
    return fig


def tolls_curves(result: StudyResult) -> bool:
    """Whether the value-of-time figure has dashed curves: the study at another toll rate
    (``StudyResult.tolls``) has value-of-time levels of the main study's."""
    t = result.tolls
    return (t is not None and bool(result.summary.values_of_time)
            and bool(set(t.summary.values_of_time) & set(result.summary.values_of_time)))


def _fig_traffic_composition(result: StudyResult):
    from matplotlib.patches import Patch

    cases = result.cases
    rows: list[tuple[Case, str]] = [(c, s) for c in cases for s in STRATEGIES]
    gap = 0.6
    ypos = []
    y = 0.0
    for i, _ in enumerate(cases):
        for _ in STRATEGIES:
            ypos.append(y)
            y += 1.0
        y += gap
    ypos_a = -np.array(ypos)
    fig = _new_figure(11.5, max(4.0, 0.24 * len(rows) + 1.9))
    axes = fig.subplots(1, 2, sharey=True)
    for ax, by in zip(axes, ("distance", "time")):  # the shares' dimensions, not strategies
        for (case, strategy), yy in zip(rows, ypos_a):
            m = result.summary.for_case(case)
            shares = m.traffic_shares[by][strategy]
            left = 0.0
            for cls in CLASSES:
                v = 100.0 * number(shares.get(cls))
                if not math.isfinite(v):
                    continue
                ax.barh(yy, v, left=left, height=0.78, color=TRAFFIC_COLOURS[cls],
                        edgecolor="white", lw=0.5)
                if v >= 9:
                    ax.text(left + v / 2, yy, f"{v:.0f}", ha="center", va="center",
                            fontsize=6.5, color="black" if cls == "average" else "white")
                left += v
            if by == "distance":
                total = fixed(m.mean_distance_mi[strategy], 2, " mi")
            else:
                total = minutes(m.mean_time_h[strategy]) + " min"
            ax.text(101.5, yy, total, va="center", fontsize=6.5, color="#333333")
        ax.set_xlim(0, 117)
        ax.set_xticks([0, 20, 40, 60, 80, 100])
        ax.set_xlabel(f"share of the mean route's {'distance' if by == 'distance' else 'time'} "
                      f"(%); mean route {'length' if by == 'distance' else 'time'} at the right")
        ax.set_title(f"By {'distance' if by == 'distance' else 'travel time'}", loc="left")
        ax.grid(axis="x", color="#dddddd", lw=0.6)
    labels = [f"{c.label} · {STRATEGY_LABELS[s]}" for c, s in rows]
    axes[0].set_yticks(ypos_a, labels)
    if len(ypos_a):
        axes[0].set_ylim(float(ypos_a.min()) - 0.7, 0.7)
    for tick, (_, s) in zip(axes[0].get_yticklabels(), rows):
        tick.set_color(STRATEGY_COLOURS[s])
        tick.set_fontsize(7.5)
    axes[0].tick_params(axis="y", length=0)
    axes[1].tick_params(axis="y", length=0)
    handles = [Patch(color=TRAFFIC_COLOURS[c], label=_traffic_label(c)) for c in CLASSES]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)
    fig.suptitle(f"Traffic composition of the mean route per case and strategy "
                 f"({traffic_word(result.summary.network.traffic)})", fontweight="bold")
    return fig


def _traffic_label(cls: str) -> str:
    i = CLASSES.index(cls)
    return f"{cls} traffic ({DRIVE_CYCLES[i]}, {SPEED_MPH[i]:g} mph)"


def _signed_pct(r: float) -> str:
    """A relative difference in percent as a bar's label: ``-12.3`` -> ``"-12%"``, ``0.4`` ->
    ``"+0.4%"``, and anything that rounds to zero -> ``"0%"`` (never ``"-0%"``).

    One decimal below 1 %, so a small difference still shows; whole percent above.
    """
    r = number(r)
    if not math.isfinite(r):
        return ""
    digits = 1 if round(abs(r), 1) < 1.0 else 0
    if round(r, digits) == 0:
        return "0%"
    return f"{r:+.{digits}f}%"


#: The top panel's marker per strategy: shapes as well as colours, for a grey print.
_STRATEGY_MARKERS = {"distance": "o", "time": "s", "cost": "D"}


def _fig_travel_time(result: StudyResult):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cases = result.cases
    n = len(cases)
    x = np.arange(n)
    fig = _new_figure(max(8.0, 1.1 * n + 2.5), 8.2)
    ax1, table, ax2 = fig.subplots(3, 1, height_ratios=[3.0, 0.62, 3.0])
    times = {s: np.array([number(result.summary.for_case(c).mean_time_h[s]) * 60.0
                          for c in cases])
             for s in STRATEGIES}

    # Top: dots, not bars, on an axis around the times, so tenths of a minute apart show.
    offset = {s: (k - 1) * 0.2 for k, s in enumerate(STRATEGIES)}
    for i in range(n):
        xs = [x[i] + offset[s] for s in STRATEGIES]
        ax1.plot(xs, [times[s][i] for s in STRATEGIES], color="#999999", lw=0.8, zorder=2)
    for s in STRATEGIES:
        ax1.plot(x + offset[s], times[s], ls="none", marker=_STRATEGY_MARKERS[s], ms=6,
                 color=STRATEGY_COLOURS[s], zorder=3)
    finite = [v for s in STRATEGIES for v in times[s] if math.isfinite(v)]
    if finite:
        lo, hi = min(finite), max(finite)
        pad = max(0.15 * (hi - lo), 0.02 * max(hi, 1e-3))
        ax1.set_ylim(lo - pad, hi + pad)
    ax1.set_ylabel("mean travel time (min)\naxis not from zero")
    ax1.set_title("Mean travel time per trip", loc="left")
    ax1.legend(handles=[Line2D([], [], ls="none", marker=_STRATEGY_MARKERS[s], ms=6,
                               color=STRATEGY_COLOURS[s], label=STRATEGY_LABELS[s])
                        for s in STRATEGIES],
               loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, frameon=False,
               borderaxespad=0.2)
    ax1.grid(axis="y", color="#dddddd", lw=0.6)
    ax1.grid(axis="x", color="#f0f0f0", lw=0.6)
    ax1.set_xticks(x)
    ax1.set_xlim(-0.6, n - 0.4)
    ax1.tick_params(axis="x", labelbottom=False)

    # The values as a table under the dots, a row per strategy: legible at any number of cases.
    rows = -np.arange(len(STRATEGIES), dtype=float)
    for y, s in zip(rows, STRATEGIES):
        for i in range(n):
            table.text(x[i], y, fixed(times[s][i], 2), ha="center", va="center", fontsize=7.5,
                       color=STRATEGY_COLOURS[s])
    table.set_ylim(rows[-1] - 0.6, 0.6)
    table.set_yticks(rows, [f"{STRATEGY_LABELS[s]} (min)" for s in STRATEGIES])
    for tick, s in zip(table.get_yticklabels(), STRATEGIES):
        tick.set_color(STRATEGY_COLOURS[s])
        tick.set_fontsize(7.5)
    table.tick_params(length=0)
    for spine in table.spines.values():
        spine.set_visible(False)
    _case_axis(table, result, x)

    for k, other in enumerate(BASELINES):
        extra = times["cost"] - times[other]
        rel = 100.0 * extra / times[other]
        bars = ax2.bar(x + (k - 0.5) * 0.36, np.nan_to_num(extra), width=0.34,
                       color=STRATEGY_COLOURS[other], zorder=2,
                       label=f"least cost minus {STRATEGY_LABELS[other]}")
        for b, v, r in zip(bars, extra, rel):
            if math.isfinite(v) and math.isfinite(r):
                ax2.annotate(_signed_pct(r), (b.get_x() + b.get_width() / 2, v),
                             xytext=(0, 2 if v >= 0 else -2), textcoords="offset points",
                             ha="center", va="bottom" if v >= 0 else "top", fontsize=7)
    ax2.axhline(0, color="black", lw=0.8)
    lo, hi = ax2.get_ylim()
    span = max(hi - lo, 0.1)
    ax2.set_ylim(lo - 0.12 * span, hi + 0.15 * span)
    ax2.set_ylabel("extra time per trip (min)")
    ax2.set_title("Extra travel time of the least-cost route (mean; % of the other route's time)",
                  loc="left")
    ax2.legend(loc="upper left", ncol=2, frameon=False,
               handles=[Patch(color=STRATEGY_COLOURS[o], label=f"least cost minus "
                              f"{STRATEGY_LABELS[o]}") for o in BASELINES])
    ax2.grid(axis="y", color="#dddddd", lw=0.6)
    _case_axis(ax2, result, x)
    fig.suptitle("Travel time of the three strategies", fontweight="bold")
    return fig


def _route_colours(labels: Iterable[str]) -> dict[str, str]:
    """A shortest route in its strategy's colour, as in the other figures; the rest in turn."""
    out: dict[str, str] = {}
    rest = iter(ROUTE_COLOURS)
    for label in labels:
        low = label.lower()
        strategy = next((s for s in BASELINES if low.startswith(STRATEGY_LABELS[s])), None)
        out[label] = STRATEGY_COLOURS[strategy] if strategy else next(rest, "#444444")
    return out


def _nice_length(target: float) -> float:
    for v in (0.05, 0.1, 0.2, 0.25, 0.5, 1, 2, 2.5, 5, 10, 20, 25, 50, 100, 200, 500):
        if v >= target:
            return float(v)
    return 1000.0


def _shift_right(xy: np.ndarray, by: float) -> np.ndarray:
    """A polyline moved ``by`` to the right of its direction of travel (y pointing up).

    Each point moves along the mitred normal of the pieces it joins, so that the shifted line
    stays ``by`` from the original along every piece (at most ``2 * by`` at a U-turn's point).

    Parameters
    ----------
    xy : numpy.ndarray
        ``(n, 2)`` points, in drawing order.
    by : float
        The distance, in the points' units.

    Returns
    -------
    numpy.ndarray
        The moved points; repeated points are dropped, a line of one point is returned as given.
    """
    xy = np.asarray(xy, dtype=float)
    if len(xy) > 1:
        xy = xy[np.concatenate(([True], np.any(np.diff(xy, axis=0) != 0, axis=1)))]
    if len(xy) < 2:
        return xy
    d = np.diff(xy, axis=0)
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    normal = np.column_stack((d[:, 1], -d[:, 0]))  # the right-hand normal of each piece
    at = np.vstack((normal[:1], normal[:-1] + normal[1:], normal[-1:]))
    # An inner point's mitre: the two normals' sum over 1 + their dot product (the cosine of
    # the turn), bounded where the line nearly doubles back.
    cos = np.einsum("ij,ij->i", normal[:-1], normal[1:])
    at[1:-1] /= np.maximum(1.0 + cos, 0.5)[:, None]
    return xy + by * at


def _driving_side(points: float, dpi_scale_trans):
    """A transform that moves each line ``points`` to the right of its direction on the page.

    Added after ``ax.transData``, it works on the drawn lines in pixels, so the two directions
    of a road stay the same distance apart at any scale of the map and any DPI (``points``
    read through ``dpi_scale_trans``, the figure's inches to pixels).
    """
    from matplotlib.path import Path as MplPath
    from matplotlib.transforms import Transform

    class DrivingSide(Transform):
        input_dims = output_dims = 2

        def transform_non_affine(self, values):
            return values  # a lone point has no direction to move across

        def transform_path_non_affine(self, path):
            pixels = points * dpi_scale_trans.get_matrix()[0, 0] / 72.0
            return MplPath(_shift_right(path.vertices, pixels))

    return DrivingSide()


def _draw_network(ax, net, fig) -> None:
    """The network's segments coloured by traffic class, heavy on top; the two directions of a
    two-way road side by side, each on its right as traffic drives (in Helsinki and in the
    paper's Shanghai), so that each direction's class shows; a one-way road on its centre line.
    """
    from matplotlib.collections import LineCollection

    n = max(net.n_nodes, 1)
    tail, head = np.asarray(net.tail, np.int64), np.asarray(net.head, np.int64)
    two_way = np.isin(head * n + tail, tail * n + head)
    beside = ax.transData + _driving_side(DIRECTION_GAP_PT / 2.0, fig.dpi_scale_trans)
    traffic = np.asarray(net.traffic)
    for code, cls in enumerate(CLASSES):  # heavy drawn last, on top
        for shifted in (False, True):
            segments = np.flatnonzero((traffic == code) & (two_way == shifted))
            if not len(segments):
                continue
            lines = [np.asarray(net.segment_geometry(int(s)), dtype=float)[:, :2]
                     for s in segments]
            ax.add_collection(LineCollection(
                lines, colors=TRAFFIC_COLOURS[cls], linewidths=NETWORK_LINE_PT, alpha=0.75,
                zorder=1, transform=beside if shifted else ax.transData), autolim=False)


#: The map's route lines (points), and how far apart, centre to centre, routes that share a
#: road are drawn: a little more than a line, so each route's colour shows beside the other.
ROUTE_LINE_PT = 2.6
ROUTE_GAP_PT = 3.4


def _trip_extent(lines: Sequence[np.ndarray]) -> tuple[float, float, float, float]:
    """The map's view of a trip: (xmin, xmax, ymin, ymax), degrees, around every point of
    ``lines`` with a margin, no narrower across than half its length along (a straight trip is
    still a map) and at least about half a mile wide."""
    pts = np.vstack([np.asarray(xy, dtype=float)[:, :2] for xy in lines if len(xy)])
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    coslat = max(math.cos(math.radians((y0 + y1) / 2.0)), 1e-6)
    w, h = (x1 - x0) * coslat, y1 - y0  # ground degrees of latitude
    side = max(w, h, 0.5 * METRES_PER_MILE / 111_320.0)
    w, h = max(w, 0.5 * side) * 1.16, max(h, 0.5 * side) * 1.16
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    return cx - w / coslat / 2.0, cx + w / coslat / 2.0, cy - h / 2.0, cy + h / 2.0


def _fig_map(result: StudyResult, sample: Sample):
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    net = result.net
    routes = list(sample.routes.items())
    colours = _route_colours(label for label, _ in routes)
    geoms = [np.asarray(r.geometry(), dtype=float)[:, :2] for _, r in routes]
    o = _node_index(net, sample.origin)
    d = _node_index(net, sample.destination)
    # The trip's own extent, not the network's: a trip of a few miles is a speck on a
    # metropolitan map.
    xmin, xmax, ymin, ymax = _trip_extent(
        [*geoms, np.array([[net.lon[o], net.lat[o]], [net.lon[d], net.lat[d]]], dtype=float)])
    lat0 = (ymin + ymax) / 2.0
    coslat = max(math.cos(math.radians(lat0)), 1e-6)
    padx = (xmax - xmin) * 0.04
    pady = (ymax - ymin) * 0.04
    # The map's height from the view's shape on an equal-distance (cos lat) scale.
    ground_w = (xmax - xmin + 2 * padx) * coslat
    ground_h = ymax - ymin + 3.5 * pady
    map_w = 7.0
    map_h = float(np.clip(map_w * ground_h / ground_w, 3.2, 9.0))
    bar_h = 0.9 + 0.5 * len(routes)
    fig = _new_figure(11.0, map_h + bar_h + 0.9)
    gs = fig.add_gridspec(2, 1, height_ratios=[map_h, bar_h])
    ax = fig.add_subplot(gs[0])
    bx = fig.add_subplot(gs[1])

    _draw_network(ax, net, fig)
    # Routes side by side where they share a road (each moved across its direction of travel by
    # its own offset), so that none hides another, each over a white underlay that lifts it off
    # the network.
    n = len(routes)
    shifted = [ax.transData + _driving_side((k - (n - 1) / 2.0) * ROUTE_GAP_PT,
                                            fig.dpi_scale_trans) for k in range(n)]
    for xy, transform in zip(geoms, shifted):
        ax.plot(xy[:, 0], xy[:, 1], color="white", lw=ROUTE_LINE_PT + 2.0,
                solid_capstyle="round", solid_joinstyle="round", zorder=2, transform=transform)
    handles = []
    for k, ((label, r), xy, transform) in enumerate(zip(routes, geoms, shifted)):
        ax.plot(xy[:, 0], xy[:, 1], color=colours[label], lw=ROUTE_LINE_PT,
                solid_capstyle="round", solid_joinstyle="round", zorder=3 + k,
                transform=transform, gid=f"route:{label}")
        handles.append(Line2D([], [], color=colours[label], lw=ROUTE_LINE_PT,
                              label=f"{label}\n{r.distance_mi:.2f} mi, {60 * r.time_h:.1f} min, "
                                    f"${r.cost_usd:.4f}"))
    z = 4 + n
    ax.plot(net.lon[o], net.lat[o], ls="none", marker="o", ms=12, mfc="white", mec="black",
            mew=2.4, zorder=z)
    ax.plot(net.lon[d], net.lat[d], ls="none", marker="s", ms=11, mfc="black", mec="white",
            mew=1.5, zorder=z)
    handles += [Line2D([], [], ls="none", marker="o", ms=9, mfc="white", mec="black", mew=2,
                       label=f"origin (node {sample.origin})"),
                Line2D([], [], ls="none", marker="s", ms=8, mfc="black", mec="white",
                       label=f"destination (node {sample.destination})")]
    traffic_handles = [Line2D([], [], color=TRAFFIC_COLOURS[c], lw=1.5, label=_traffic_label(c))
                       for c in CLASSES]

    ax.set_xlim(xmin - padx, xmax + padx)
    ax.set_ylim(ymin - 2.5 * pady, ymax + pady)
    ax.set_aspect(1.0 / coslat)
    ax.set_anchor("NW")  # spare width goes to the right, where the legends are
    ax.set_xlabel("longitude (degrees east)")
    ax.set_ylabel("latitude (degrees north)")
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(6))
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.tick_params(labelsize=7.5)
    first = ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8,
                      frameon=False, labelspacing=0.9, title="Routes", title_fontsize=8.5,
                      alignment="left")
    ax.add_artist(first)
    ax.legend(handles=traffic_handles, loc="lower left", bbox_to_anchor=(1.02, 0.0), fontsize=8,
              frameon=False, title=f"Network: {traffic_word(result.summary.network.traffic)}",
              title_fontsize=8.5,
              alignment="left")
    ax.set_title(sample.title, loc="left", fontweight="bold")

    # Scale bar (lower left) and attribution (lower right).
    deg_per_mile_lat = METRES_PER_MILE / 111_320.0
    bar_mi = _nice_length(ground_w / deg_per_mile_lat / 6.0)
    bar_deg = bar_mi * deg_per_mile_lat / coslat
    x0 = xmin - padx + 0.03 * (xmax - xmin + 2 * padx)
    y0 = ymin - 1.7 * pady
    ax.plot([x0, x0 + bar_deg], [y0, y0], color="black", lw=2.5, zorder=z,
            solid_capstyle="butt")
    ax.annotate(f"{bar_mi:g} mi", (x0 + bar_deg / 2, y0), xytext=(0, 3),
                textcoords="offset points", ha="center", va="bottom", fontsize=7.5, zorder=z,
                bbox=_LABEL_BOX)
    attribution = str(result.summary.network.attribution or "")
    if attribution:
        ax.text(0.995, 0.006, attribution, transform=ax.transAxes, ha="right", va="bottom",
                fontsize=7, color="#333333", zorder=z,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.85, "pad": 1.5})

    _route_breakdown(bx, routes, colours)
    return fig


def _route_breakdown(ax, routes: Sequence[tuple[str, Route]], colours: Mapping[str, str]) -> None:
    """Each route's segments in driving order, as a bar of their lengths by traffic class."""
    from matplotlib.patches import Patch

    longest = max((r.distance_mi for _, r in routes), default=1.0) or 1.0
    ys = -np.arange(len(routes), dtype=float)
    switch_drawn = False
    for y, (label, r) in zip(ys, routes):
        rows = r.segment_rows()
        widths = np.array([row["distance_mi"] for row in rows], dtype=float)
        lefts = np.concatenate(([0.0], np.cumsum(widths)[:-1])) if len(widths) else widths
        cols = [TRAFFIC_COLOURS.get(row["traffic"], "#999999") for row in rows]
        ax.barh(np.full(len(widths), y), widths, left=lefts, height=0.62, color=cols,
                edgecolor="white", lw=0.6)
        # Right of the axes (x in axes units), so the distance axis ends at the longest route.
        ax.text(1.012, y,
                f"{r.distance_mi:.2f} mi · {60 * r.time_h:.1f} min · ${r.cost_usd:.4f}"
                + ("" if r.feasible else " · infeasible"),
                transform=ax.get_yaxis_transform(), ha="left", va="center", fontsize=7.5,
                clip_on=False)
        if r.switch_to_gasoline_mi is not None:
            s = float(r.switch_to_gasoline_mi)
            ax.plot([s, s], [y - 0.42, y + 0.42], color="black", lw=1.8)
            switch_drawn = True
    ax.set_yticks(ys, [label for label, _ in routes])
    for tick, (label, _) in zip(ax.get_yticklabels(), routes):
        tick.set_color(colours[label])
        tick.set_fontweight("bold")
    ax.set_xlim(0, longest)
    ax.set_ylim(ys[-1] - 0.6 if len(ys) else -0.6, 0.6)
    ax.set_xlabel("distance along the route (mi); each block is one segment")
    ax.grid(axis="x", color="#dddddd", lw=0.6)
    ax.set_axisbelow(True)
    handles = [Patch(color=TRAFFIC_COLOURS[c], label=f"{c}") for c in CLASSES]
    if switch_drawn:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="black", lw=1.8,
                              label="battery spent (gasoline after)"))
    ax.legend(handles=handles, loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=len(handles),
              fontsize=7, frameon=False, borderaxespad=0.2)
    ax.set_title("Segments in driving order, coloured by traffic class", loc="left", fontsize=9)

