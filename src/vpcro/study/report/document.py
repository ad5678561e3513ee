"""The study report: figures (PNG) and the report as Markdown and as self-contained HTML.

``write_figures`` draws the counterparts of the paper's Section 4 figures from a ``StudyResult``;
``render_markdown`` and ``render_html`` give the same report (network and provenance, vehicles
and prices, definitions, figures with captions, results per case, the state-of-charge study and
the paper's numbers beside the measured ones). The HTML embeds every figure as a base64 data URI
and loads nothing from anywhere else, so it opens offline.

Figures are drawn with matplotlib's object-oriented API on the Agg canvas (no pyplot, no global
backend switch) under matplotlib's default style, and saved without a ``Software`` tag, so the same
result gives byte-identical PNG files with the same matplotlib and fonts.
"""

from __future__ import annotations

import base64
import html
import math
import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ...core.routes import Route, price_route
from ...core.traffic import CLASSES, DRIVE_CYCLES, METRES_PER_MILE, SPEED_MPH
from ...core.vehicles import CONVENTIONAL
from ..results import PAPER, STRATEGIES, Case, Sample, StudyResult

__all__ = ["FIGURES", "render_html", "render_markdown", "write_figures"]

DPI = 120

#: Figure names (file stem) in report order.
FIGURES: tuple[str, ...] = ("changed_routes", "savings_vs_distance", "savings_vs_time",
                            "traffic_composition", "travel_time", "map_cv_hev", "map_phev_soc")

#: The sample each map figure draws (``StudyResult.samples`` key).
MAP_SAMPLES = {"map_cv_hev": "cv_hev", "map_phev_soc": "phev_soc"}

STRATEGY_LABELS = {"distance": "shortest distance", "time": "shortest time", "cost": "least cost"}
STRATEGY_COLOURS = {"distance": "#1f5fbf", "time": "#8e44ad", "cost": "#222222"}
TRAFFIC_COLOURS = {"low": "#2e9e44", "average": "#f0a202", "heavy": "#d62728"}
#: Route colours on the maps after the strategy ones: none of them is a traffic colour.
ROUTE_COLOURS = ("#222222", "#d81b9a", "#00a0b0", "#7f5a2b", "#555555")
PAPER_COLOUR = "#888888"
_LABEL_BOX = {"facecolor": "white", "edgecolor": "none", "alpha": 0.75, "pad": 0.6}

_MISSING_CV_HEV = (
    "No trip on this network has a least-cost route for the CV that differs from both the HEV's "
    "least-cost route and the shortest-distance route, so there is no map for this comparison "
    "(sample missing).")


# --------------------------------------------------------------------------------------------
# Reading the result


def _num(x: Any) -> float:
    """``x`` as a float, NaN when it is missing or not a number."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def _soc_key_match(socs: Mapping[str, Any], soc: float) -> Any:
    for key in (f"{soc:g}", str(soc), f"{soc:.1f}", f"{soc:.2f}"):
        if key in socs:
            return socs[key]
    for key, value in socs.items():
        if abs(_num(key) - soc) < 1e-9:
            return value
    return None


def _metrics(result: StudyResult, case: Case) -> dict[str, Any]:
    """The summary's METRICS of ``case`` (empty when the summary has none)."""
    vehicles = result.summary.get("vehicles") or {}
    socs = (vehicles.get(case.vehicle.name) or {}).get("soc") or {}
    return _soc_key_match(socs, case.soc) or {}


def _get(d: Any, *keys: str) -> float:
    for k in keys:
        if not isinstance(d, Mapping):
            return math.nan
        d = d.get(k)
    return _num(d)


def _paper(result: StudyResult) -> dict[str, Any]:
    paper = result.summary.get("paper")
    return paper if isinstance(paper, Mapping) and paper else PAPER


def _reference_socs(cases: Sequence[Case]) -> dict[str, float]:
    """Each vehicle's highest state of charge among the cases."""
    top: dict[str, float] = {}
    for c in cases:
        top[c.vehicle.name] = max(top.get(c.vehicle.name, -1.0), c.soc)
    return top


def _is_reference(case: Case, top: Mapping[str, float]) -> bool:
    return case.soc == top.get(case.vehicle.name)


def _node_index(net, node_id: Any) -> int:
    """``net.node_index``, also for a numpy scalar id (as read back from a pairs column)."""
    if isinstance(node_id, np.generic):
        node_id = node_id.item()
    return net.node_index(node_id)


def _network_info(result: StudyResult) -> dict[str, Any]:
    """The summary's network block, completed from the network's metadata and arrays."""
    info = dict(result.summary.get("network") or {})
    meta = result.net.metadata or {}
    for key in ("name", "source", "attribution", "licence", "traffic", "description"):
        if key not in info and isinstance(meta.get(key), str):
            info[key] = meta[key]
    info.setdefault("nodes", result.net.n_nodes)
    info.setdefault("segments", result.net.n_segments)
    info.setdefault("road_mi", float(result.net.length_mi.sum()))
    return info


def _traffic_kind(result: StudyResult) -> str | None:
    """"simulated" or "modelled" when the network's traffic provenance says so, else None."""
    text = str(_network_info(result).get("traffic") or "").lower()
    if "simulat" in text:
        return "simulated"
    if re.search(r"\bmodel+ed\b|\bsynthetic\b", text):
        return "modelled"
    return None


def _traffic_word(result: StudyResult) -> str:
    """"simulated traffic" / "modelled traffic" / "traffic", for captions."""
    kind = _traffic_kind(result)
    return f"{kind} traffic" if kind else "traffic"


def _attribution(result: StudyResult) -> str:
    meta = result.net.metadata or {}
    att = meta.get("attribution") or _network_info(result).get("attribution")
    return str(att) if att else ""


def _column(result: StudyResult, name: str) -> np.ndarray | None:
    col = result.pairs.get(name) if result.pairs else None
    return None if col is None else np.asarray(col)


def _case_rows(result: StudyResult) -> list[np.ndarray]:
    """Boolean row masks of ``result.pairs``, one per case."""
    labels = _column(result, "case")
    if labels is None:
        return [np.zeros(0, bool) for _ in result.cases]
    labels = labels.astype(str)
    return [labels == c.label for c in result.cases]


def _changed_savings(result: StudyResult, other: str) -> list[np.ndarray]:
    """Per case, the savings (%) over ``other``'s route on the pairs whose route changed."""
    changed = _column(result, f"changed_vs_{other}")
    saving = _column(result, f"saving_vs_{other}_pct")
    out = []
    for rows in _case_rows(result):
        if changed is None or saving is None or not len(rows):
            out.append(np.zeros(0))
            continue
        keep = rows & changed.astype(bool)
        values = saving[keep].astype(float)
        out.append(values[np.isfinite(values)])
    return out


# --------------------------------------------------------------------------------------------
# Formatting


def _pct(x: Any, digits: int = 1) -> str:
    v = _num(x)
    return "—" if not math.isfinite(v) else f"{v:.{digits}f}%"


def _fmt(x: Any, digits: int = 2, unit: str = "") -> str:
    v = _num(x)
    return "—" if not math.isfinite(v) else f"{v:.{digits}f}{unit}"


def _minutes(hours: Any, digits: int = 1) -> str:
    v = _num(hours)
    return "—" if not math.isfinite(v) else f"{60.0 * v:.{digits}f}"


def _usd(x: Any, digits: int = 4) -> str:
    v = _num(x)
    return "—" if not math.isfinite(v) else f"${v:.{digits}f}"


def _soc_pct(soc: Any) -> str:
    v = _num(soc)
    return "—" if not math.isfinite(v) else f"{v:.0%}"


def _factors(arr: Any) -> str:
    if arr is None:
        return "—"
    return " / ".join(f"{float(x):g}" for x in arr)


def _paper_pct(x: Any) -> str:
    v = _num(x)
    return "—" if not math.isfinite(v) else f"{v:g}%"


# --------------------------------------------------------------------------------------------
# Figures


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


def write_figures(result: StudyResult, folder: Path) -> dict[str, Path]:
    """Draw the report's figures into ``folder`` (created if needed): figure name -> PNG path.

    A map whose sample is missing from ``result.samples`` is not drawn (the report says so).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    with _style():
        out["changed_routes"] = _save(_fig_changed_routes(result), folder / "changed_routes.png")
        for other in ("distance", "time"):
            name = f"savings_vs_{other}"
            out[name] = _save(_fig_savings(result, other), folder / f"{name}.png")
        out["traffic_composition"] = _save(_fig_traffic_composition(result),
                                           folder / "traffic_composition.png")
        out["travel_time"] = _save(_fig_travel_time(result), folder / "travel_time.png")
        for name, key in MAP_SAMPLES.items():
            sample = (result.samples or {}).get(key)
            if sample is not None and sample.routes:
                out[name] = _save(_fig_map(result, sample), folder / f"{name}.png")
    return out


def _case_axis(ax, result: StudyResult, x: np.ndarray, extra: Sequence[str] | None = None) -> None:
    labels = [c.label.replace(" @ ", "\n@ ") for c in result.cases]
    if extra is not None:
        labels = [f"{a}\n{b}" for a, b in zip(labels, extra)]
    ax.set_xticks(x, labels)
    ax.set_xlim(-0.6, len(result.cases) - 0.4)


def _fig_changed_routes(result: StudyResult):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cases = result.cases
    n = len(cases)
    x = np.arange(n)
    paper = _paper(result)
    top = _reference_socs(cases)
    fig = _new_figure(max(7.5, 1.0 * n + 2.5), 7.4)
    axes = fig.subplots(2, 1, sharex=False)
    keys = {"distance": "vs_shortest_distance", "time": "vs_shortest_time"}
    for ax, other in zip(axes, ("distance", "time")):
        m = [_metrics(result, c).get(keys[other]) or {} for c in cases]
        changed = np.array([_get(v, "changed_pct") for v in m])
        avg = np.array([_get(v, "avg_saving_pct") for v in m])
        mx = np.array([_get(v, "max_saving_pct") for v in m])
        colour = STRATEGY_COLOURS[other]
        bars = ax.bar(x, np.nan_to_num(changed), width=0.6, color=colour, alpha=0.85,
                      zorder=2)
        for b, v in zip(bars, changed):
            if math.isfinite(v):  # inside the bar's top, or above a short bar
                inside = v >= 12
                ax.annotate(f"{v:.0f}%", (b.get_x() + 0.03, v), xytext=(0, -2 if inside else 2),
                            textcoords="offset points", ha="left",
                            va="top" if inside else "bottom", fontsize=7.5,
                            color="white" if inside else colour, fontweight="bold")
        ax.plot(x, avg, ls="none", marker="D", ms=6.5, mfc="white", mec="black", mew=1.3,
                zorder=4)
        ax.plot(x, mx, ls="none", marker="^", ms=8, mfc="black", mec="black", zorder=4)
        for xi, a, b in zip(x, avg, mx):
            for v in (a, b):
                if math.isfinite(v):
                    ax.annotate(f"{v:.1f}", (xi, v), xytext=(7, -3), textcoords="offset points",
                                fontsize=7, bbox=_LABEL_BOX)
        # The paper's changed share, beside the cases it speaks of (each vehicle's top SOC).
        px, py = [], []
        for i, c in enumerate(cases):
            if not _is_reference(c, top):
                continue
            v = _paper_changed(paper, other, c)
            if math.isfinite(v):
                px.append(i)
                py.append(v)
        ax.plot(px, py, ls="none", marker="_", ms=26, mew=2.2, color=PAPER_COLOUR, zorder=3)
        ax.set_ylim(0, 105)
        ax.set_ylabel("percent")
        ax.set_title(f"Least cost against the {STRATEGY_LABELS[other]} route", loc="left")
        ax.grid(axis="y", color="#dddddd", lw=0.6)
        _case_axis(ax, result, x)
    handles = [Patch(color=STRATEGY_COLOURS["distance"], alpha=0.85,
                     label="pairs changed vs shortest distance (% of pairs)"),
               Patch(color=STRATEGY_COLOURS["time"], alpha=0.85,
                     label="pairs changed vs shortest time (% of pairs)"),
               Line2D([], [], ls="none", marker="D", mfc="white", mec="black", mew=1.3,
                      label="average saving on changed pairs (% of cost)"),
               Line2D([], [], ls="none", marker="^", mfc="black", mec="black", ms=8,
                      label="maximum saving (% of cost)"),
               Line2D([], [], ls="none", marker="_", ms=16, mew=2.2, color=PAPER_COLOUR,
                      label="paper: pairs changed (%)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)
    fig.suptitle("Pairs whose least-cost route is strictly cheaper, and the savings",
                 fontweight="bold")
    return fig


def _paper_changed(paper: Mapping[str, Any], other: str, case: Case) -> float:
    group = "CV" if case.vehicle.kind == CONVENTIONAL else "electrified"
    if other == "distance":
        return _get(paper, "vs_shortest_distance", group, "changed_pct")
    # The paper: "about 45% and 85% of the trips ... for CV and electrified vehicles".
    return _get(paper, "vs_shortest_time_changed_pct", "CV" if group == "CV" else "electrified")


def _fig_savings(result: StudyResult, other: str):
    cases = result.cases
    n = len(cases)
    data = _changed_savings(result, other)
    rows = _case_rows(result)
    fig = _new_figure(max(7.5, 1.0 * n + 2.5), 4.8)
    ax = fig.subplots()
    colour = STRATEGY_COLOURS[other]
    x = np.arange(n)
    present = [i for i in range(n) if len(data[i])]
    if present:
        bp = ax.boxplot([data[i] for i in present], positions=[x[i] for i in present],
                        widths=0.55, patch_artist=True, showmeans=True,
                        medianprops={"color": "black", "lw": 1.4},
                        meanprops={"marker": "D", "mfc": "white", "mec": "black", "ms": 5},
                        flierprops={"marker": "o", "ms": 2.5, "mfc": colour, "mec": "none",
                                    "alpha": 0.45},
                        whiskerprops={"color": colour}, capprops={"color": colour})
        for box in bp["boxes"]:
            box.set_facecolor(colour)
            box.set_alpha(0.45)
            box.set_edgecolor(colour)
    for i in range(n):
        if not len(data[i]):
            ax.text(x[i], 0.5, "no changed\npairs", ha="center", va="bottom", fontsize=7.5,
                    color="#555555")
    top = max((float(np.max(d)) for d in data if len(d)), default=1.0)
    ax.set_ylim(0, max(1.0, top) * 1.08)
    extra = []
    for i in range(n):
        total = int(np.count_nonzero(rows[i])) if len(rows[i]) else 0
        share = f" ({100.0 * len(data[i]) / total:.0f}%)" if total else ""
        extra.append(f"n = {len(data[i])}{share}")
    _case_axis(ax, result, x, extra)
    ax.set_ylabel("cost saving of the least-cost route (%)")
    ax.grid(axis="y", color="#dddddd", lw=0.6)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig.legend(handles=[Patch(facecolor=colour, alpha=0.45, edgecolor=colour,
                             label="middle half of the savings (box), median (line)"),
                       Line2D([], [], ls="none", marker="D", mfc="white", mec="black", ms=5,
                              label="mean saving"),
                       Line2D([], [], ls="none", marker="o", ms=3, mfc=colour, mec="none",
                              alpha=0.6, label="beyond 1.5 x box height")],
              loc="outside lower center", ncol=3, frameon=False)
    fig.suptitle(f"Savings of the least-cost route over the {STRATEGY_LABELS[other]} route",
                 fontweight="bold")
    ax.set_title("on the pairs where it is strictly cheaper; n = pairs changed (share of pairs)",
                 loc="left", fontsize=9)
    return fig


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
    for ax, by in zip(axes, ("distance", "time")):
        for (case, strategy), yy in zip(rows, ypos_a):
            m = _metrics(result, case)
            shares = ((m.get("traffic_shares") or {}).get(by) or {}).get(strategy) or {}
            left = 0.0
            for cls in CLASSES:
                v = 100.0 * _num(shares.get(cls))
                if not math.isfinite(v):
                    continue
                ax.barh(yy, v, left=left, height=0.78, color=TRAFFIC_COLOURS[cls],
                        edgecolor="white", lw=0.5)
                if v >= 9:
                    ax.text(left + v / 2, yy, f"{v:.0f}", ha="center", va="center",
                            fontsize=6.5, color="black" if cls == "average" else "white")
                left += v
            if by == "distance":
                total = _fmt(_get(m, "mean_distance_mi", strategy), 2, " mi")
            else:
                total = _minutes(_get(m, "mean_time_h", strategy)) + " min"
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
                 f"({_traffic_word(result)})", fontweight="bold")
    return fig


def _traffic_label(cls: str) -> str:
    i = CLASSES.index(cls)
    return f"{cls} traffic ({DRIVE_CYCLES[i]}, {SPEED_MPH[i]:g} mph)"


def _fig_travel_time(result: StudyResult):
    from matplotlib.patches import Patch

    cases = result.cases
    n = len(cases)
    x = np.arange(n)
    fig = _new_figure(max(8.0, 1.1 * n + 2.5), 7.4)
    ax1, ax2 = fig.subplots(2, 1)
    width = 0.26
    times = {s: np.array([_get(_metrics(result, c), "mean_time_h", s) * 60.0 for c in cases])
             for s in STRATEGIES}
    for k, s in enumerate(STRATEGIES):
        bars = ax1.bar(x + (k - 1) * width, np.nan_to_num(times[s]), width=width * 0.95,
                       color=STRATEGY_COLOURS[s], label=STRATEGY_LABELS[s], zorder=2)
        for b, v in zip(bars, times[s]):
            if math.isfinite(v):
                ax1.annotate(f"{v:.1f}", (b.get_x() + b.get_width() / 2, v), xytext=(0, 1.5),
                             textcoords="offset points", ha="center", va="bottom", fontsize=6,
                             rotation=90)
    finite = [v for s in STRATEGIES for v in times[s] if math.isfinite(v)]
    ax1.set_ylim(0, (max(finite) if finite else 1.0) * 1.22)
    ax1.set_ylabel("mean travel time (min)")
    ax1.set_title("Mean travel time per trip", loc="left")
    ax1.legend(loc="upper left", ncol=3, frameon=False)
    ax1.grid(axis="y", color="#dddddd", lw=0.6)
    _case_axis(ax1, result, x)

    for k, other in enumerate(("distance", "time")):
        extra = times["cost"] - times[other]
        rel = 100.0 * extra / times[other]
        bars = ax2.bar(x + (k - 0.5) * 0.36, np.nan_to_num(extra), width=0.34,
                       color=STRATEGY_COLOURS[other], zorder=2,
                       label=f"least cost minus {STRATEGY_LABELS[other]}")
        for b, v, r in zip(bars, extra, rel):
            if math.isfinite(v) and math.isfinite(r):
                ax2.annotate(f"{r:+.0f}%", (b.get_x() + b.get_width() / 2, v),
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
                              f"{STRATEGY_LABELS[o]}") for o in ("distance", "time")])
    ax2.grid(axis="y", color="#dddddd", lw=0.6)
    _case_axis(ax2, result, x)
    fig.suptitle("Travel time of the three strategies", fontweight="bold")
    return fig


def _route_colours(labels: Iterable[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    rest = iter(ROUTE_COLOURS)
    for label in labels:
        low = label.lower()
        if low.startswith("shortest distance"):
            out[label] = STRATEGY_COLOURS["distance"]
        elif low.startswith("shortest time"):
            out[label] = STRATEGY_COLOURS["time"]
        else:
            out[label] = next(rest, "#444444")
    return out


def _nice_length(target: float) -> float:
    for v in (0.05, 0.1, 0.2, 0.25, 0.5, 1, 2, 2.5, 5, 10, 20, 25, 50, 100, 200, 500):
        if v >= target:
            return float(v)
    return 1000.0


def _fig_map(result: StudyResult, sample: Sample):
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    net = result.net
    routes = list(sample.routes.items())
    colours = _route_colours(label for label, _ in routes)
    if net.n_nodes:
        xmin, xmax = float(np.min(net.lon)), float(np.max(net.lon))
        ymin, ymax = float(np.min(net.lat)), float(np.max(net.lat))
    else:
        xmin = xmax = ymin = ymax = 0.0
    lat0 = (ymin + ymax) / 2.0
    coslat = max(math.cos(math.radians(lat0)), 1e-6)
    padx = max((xmax - xmin) * 0.04, 1e-4)
    pady = max((ymax - ymin) * 0.04, 1e-4)
    # The map's height from the network's shape on an equal-distance (cos lat) scale.
    ground_w = (xmax - xmin + 2 * padx) * coslat
    ground_h = ymax - ymin + 3.5 * pady
    map_w = 7.0
    map_h = float(np.clip(map_w * ground_h / ground_w, 3.2, 9.0))
    bar_h = 0.9 + 0.5 * len(routes)
    fig = _new_figure(11.0, map_h + bar_h + 0.9)
    gs = fig.add_gridspec(2, 1, height_ratios=[map_h, bar_h])
    ax = fig.add_subplot(gs[0])
    bx = fig.add_subplot(gs[1])

    order = np.argsort(np.asarray(net.traffic), kind="stable")  # heavy drawn last, on top
    lines = [np.asarray(net.segment_geometry(int(s)), dtype=float)[:, :2] for s in order]
    ax.add_collection(LineCollection(
        lines, colors=[TRAFFIC_COLOURS[CLASSES[int(net.traffic[s])]] for s in order],
        linewidths=1.0, alpha=0.75, zorder=1))
    # Routes nested where they overlap: the first widest, each next one narrower on top, all
    # over one white underlay that lifts them off the network.
    n = len(routes)
    widths = [2.2 + 3.2 * (n - 1 - k) for k in range(n)]
    geoms = [np.asarray(r.geometry(), dtype=float)[:, :2] for _, r in routes]
    for xy, lw in zip(geoms, widths):
        ax.plot(xy[:, 0], xy[:, 1], color="white", lw=lw + 2.5, solid_capstyle="round",
                solid_joinstyle="round", zorder=2)
    handles = []
    for k, ((label, r), xy, lw) in enumerate(zip(routes, geoms, widths)):
        ax.plot(xy[:, 0], xy[:, 1], color=colours[label], lw=lw, solid_capstyle="round",
                solid_joinstyle="round", zorder=3 + k)
        handles.append(Line2D([], [], color=colours[label], lw=min(lw, 5.0),
                              label=f"{label}\n{r.distance_mi:.2f} mi, {60 * r.time_h:.1f} min, "
                                    f"${r.cost_usd:.4f}"))
    o = _node_index(net, sample.origin)
    d = _node_index(net, sample.destination)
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
              frameon=False, title=f"Network: {_traffic_word(result)}", title_fontsize=8.5,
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
                textcoords="offset points", ha="center", va="bottom", fontsize=7.5, zorder=z)
    attribution = _attribution(result)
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
        ax.text(r.distance_mi + longest * 0.015, y,
                f"{r.distance_mi:.2f} mi · {60 * r.time_h:.1f} min · ${r.cost_usd:.4f}"
                + ("" if r.feasible else " · infeasible"),
                va="center", fontsize=7.5)
        if r.switch_to_gasoline_mi is not None:
            s = float(r.switch_to_gasoline_mi)
            ax.plot([s, s], [y - 0.42, y + 0.42], color="black", lw=1.8)
            switch_drawn = True
    ax.set_yticks(ys, [label for label, _ in routes])
    for tick, (label, _) in zip(ax.get_yticklabels(), routes):
        tick.set_color(colours[label])
        tick.set_fontweight("bold")
    ax.set_xlim(0, longest * 1.42)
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


# --------------------------------------------------------------------------------------------
# The report as blocks, rendered to Markdown or HTML


# A block is ("h", level, text) | ("p", text) | ("note", text) | ("ul", [text])
# | ("table", headers, rows) | ("fig", name, caption) | ("missing", text).


def _soc_vehicle(result: StudyResult) -> tuple[str, float, float] | None:
    """The SOC sample's vehicle and its highest and lowest SOC (the study's first SOC vehicle)."""
    for name in (result.summary or {}).get("soc_study") or {}:
        socs = [c.soc for c in result.cases if c.vehicle.name == name]
        if len(socs) > 1:
            return name, max(socs), min(socs)
    return None


def _soc_phrase(result: StudyResult) -> str:
    found = _soc_vehicle(result)
    if found is None:
        return "the plug-in vehicle's least-cost routes at its highest and lowest state of charge"
    name, hi, lo = found
    return f"the {name}'s least-cost routes starting at {hi:.0%} and at {lo:.0%} state of charge"


def _missing_sample(result: StudyResult, key: str) -> str:
    if key == "cv_hev":
        return _MISSING_CV_HEV
    found = _soc_vehicle(result)
    if found is None:
        return ("No vehicle was studied at more than one state of charge, so there is no map of "
                "routes at different states of charge (sample missing).")
    name, hi, lo = found
    return (f"No trip on this network has a {name} least-cost route at {hi:.0%} state of charge "
            f"that costs strictly more at {lo:.0%} than the least-cost route at {lo:.0%}, so "
            f"there is no map for this comparison (sample missing).")


def _captions(result: StudyResult) -> dict[str, str]:
    traffic = _traffic_word(result)
    return {
        "changed_routes": (
            "Share of origin-destination pairs whose least-cost route is strictly cheaper than "
            "the shortest-distance route (top) and the shortest-time route (bottom), per case, "
            "with the average saving on those pairs (diamonds) and the largest saving "
            "(triangles), in percent of the other route's cost; grey dashes are the paper's "
            "shares (counterpart of the paper's Fig. 4)."),
        "savings_vs_distance": (
            "Distribution of the least-cost route's saving over the shortest-distance route, on "
            "the pairs where it is strictly cheaper, per case; n is the number of such pairs "
            "(counterpart of Fig. 5a, and of Fig. 9a for the PHEV20 at several states of "
            "charge)."),
        "savings_vs_time": (
            "Distribution of the least-cost route's saving over the shortest-time route, on the "
            "pairs where it is strictly cheaper, per case (counterpart of Fig. 5b and Fig. 9b)."),
        "traffic_composition": (
            f"Traffic composition ({traffic}) of the mean route of each strategy per case: the "
            "share of its distance (left) and of its travel time (right) in low, average and "
            "heavy traffic, with the mean route's length and time at the right of each bar "
            "(counterpart of Fig. 8)."),
        "travel_time": (
            "Mean travel time per trip of each strategy per case (top), and how much longer "
            "the least-cost route takes than the shortest-distance and the shortest-time routes "
            "(bottom; labels in percent) (counterpart of Fig. 13)."),
        "map_cv_hev": (
            f"A sample trip: the shortest-distance route and the least-cost routes of the CV and "
            f"the HEV, over the network coloured by {traffic} class; below, each route's segments "
            f"in driving order, coloured by traffic class, with its length, time and cost for "
            f"its vehicle (counterpart of Figs. 2, 6 and 7)."),
        "map_phev_soc": (
            f"A sample trip: {_soc_phrase(result)}, over the network coloured by {traffic} "
            f"class; below, each route's segments "
            f"with its length, time and cost (a black tick marks where the battery is spent) "
            f"(counterpart of Figs. 10 and 11; the cost table below is Fig. 12's)."),
    }


def _blocks(result: StudyResult) -> list[tuple]:
    s = result.summary or {}
    info = _network_info(result)
    kind = _traffic_kind(result)
    traffic = _traffic_word(result)
    name = str(info.get("name") or "unnamed network")
    out: list[tuple] = [("h", 1, f"VPCRO study: {name}")]
    out.append(("p", (
        "Least-cost routes (vehicle powertrain connected route optimisation, VPCRO) against the "
        "shortest-distance and the shortest-time routes for every origin-destination pair of "
        "the network and every vehicle, following Qiao and Karabasoglu, \"Vehicle Powertrain "
        "Connected Route Optimization for Conventional, Hybrid and Plug-in Electric Vehicles\", "
        "Section 4. Every route is priced with the same cost model (docs/model.md).")))

    # Network and provenance.
    out.append(("h", 2, "Network and provenance"))
    road_mi = _num(info.get("road_mi"))
    items = [f"Name: {name}"]
    if info.get("description"):
        items.append(f"Description: {info['description']}")
    if info.get("source"):
        items.append(f"Source: {info['source']}")
    if info.get("file"):
        items.append(f"Network file: {info['file']}")
    items.append(f"Size: {info.get('nodes', '—')} nodes, {info.get('segments', '—')} directed "
                 f"segments, {_fmt(road_mi, 2)} mi of road (each direction counted)")
    if info.get("licence"):
        items.append(f"Licence: {info['licence']}")
    if info.get("attribution"):
        items.append(f"Attribution: {info['attribution']}")
    net = result.net
    total = float(net.length_mi.sum()) or 1.0
    shares = [f"{100 * float(net.length_mi[net.traffic == i].sum()) / total:.0f}% {c}"
              for i, c in enumerate(CLASSES)]
    if info.get("traffic"):
        items.append(f"Traffic: {info['traffic']}")
    else:
        items.append("Traffic: provenance not recorded in the network's metadata")
    items.append(f"Road length by traffic class: {', '.join(shares)}")
    out.append(("ul", items))
    if kind:
        out.append(("note", (
            f"The traffic on this network is {kind}, not measured: every result below holds for "
            f"this {traffic}, not for observed traffic.")))
    origins = s.get("origins")
    pairs = s.get("pairs")
    if pairs is None:
        scope = "the number of pairs is not recorded in the summary."
    elif s.get("sampled"):
        seed = s.get("seed")
        scope = (f"{pairs} ordered origin-destination pairs per case, from a random sample of "
                 f"{origins} origins (seed {seed}).")
    else:
        scope = f"{pairs} ordered origin-destination pairs per case, from all {origins} origins."
    out.append(("p", f"Study: {scope}"))

    # Vehicles and prices.
    out.append(("h", 2, "Vehicles and prices"))
    prices = s.get("prices") or {}
    pe_ = _num(prices.get("electricity_usd_per_kwh", result.prices.electricity_usd_per_kwh))
    pg_ = _num(prices.get("gasoline_usd_per_gal", result.prices.gasoline_usd_per_gal))
    out.append(("p", (
        f"Energy prices: electricity ${pe_:g}/kWh, gasoline ${pg_:g}/US gal. Each traffic class "
        "stands for a drive cycle that fixes its speed: "
        + ", ".join(f"{c} = {DRIVE_CYCLES[i]} {SPEED_MPH[i]:g} mph" for i, c in enumerate(CLASSES))
        + ". Conversion factors are given per class as low / average / heavy; those of the "
        "shipped vehicle library are the paper's modelled values (Tables 1-3), not measurements "
        "of particular cars.")))
    rows = []
    for c in result.cases:
        v = c.vehicle
        rows.append([c.label, v.kind, _fmt(v.battery_kwh, 1) if v.battery_kwh else "—",
                     _soc_pct(c.soc) if v.uses_battery else "—",
                     _fmt(v.usable_energy_kwh(c.soc), 2) if v.uses_battery else "—",
                     _factors(v.mi_per_gal), _factors(v.mi_per_kwh)])
    out.append(("table", ["case", "powertrain", "battery (kWh)", "initial SOC",
                          "usable energy (kWh)", "mi/gal (low / avg / heavy)",
                          "mi/kWh (low / avg / heavy)"], rows))

    # Definitions.
    defs = s.get("definitions") or {}
    if defs:
        out.append(("h", 2, "Definitions"))
        out.append(("ul", [f"{k}: {v}" for k, v in defs.items()]))

    # Figures and results.
    captions = _captions(result)
    out.append(("h", 2, "Changed routes and savings"))
    out.append(("fig", "changed_routes", captions["changed_routes"]))
    out.append(("fig", "savings_vs_distance", captions["savings_vs_distance"]))
    out.append(("fig", "savings_vs_time", captions["savings_vs_time"]))
    out.append(("h", 3, "Results per case"))
    rows = []
    for c in result.cases:
        m = _metrics(result, c)
        d, t = m.get("vs_shortest_distance") or {}, m.get("vs_shortest_time") or {}
        rows.append([c.label, _pct(d.get("changed_pct")), _pct(d.get("avg_saving_pct")),
                     _pct(d.get("max_saving_pct")), _pct(t.get("changed_pct")),
                     _pct(t.get("avg_saving_pct")), _pct(t.get("max_saving_pct"))])
    out.append(("table", ["case", "changed vs SD", "avg saving vs SD", "max saving vs SD",
                          "changed vs ST", "avg saving vs ST", "max saving vs ST"], rows))
    out.append(("p", ("SD: shortest distance, ST: shortest time. Changed: share of pairs whose "
                      "least-cost route is strictly cheaper; savings in percent of the other "
                      "route's cost, averaged over the changed pairs.")))
    rows = []
    infeasible = []
    unknown_feasibility = False
    for c in result.cases:
        m = _metrics(result, c)
        row = [c.label]
        row += [_fmt(_get(m, "mean_distance_mi", st), 2) for st in STRATEGIES]
        row += [_minutes(_get(m, "mean_time_h", st)) for st in STRATEGIES]
        row += [_usd(_get(m, "mean_cost_usd", st)) for st in STRATEGIES]
        rows.append(row)
        for st in STRATEGIES:
            v = _get(m, "infeasible_pct", st)
            if not math.isfinite(v):
                unknown_feasibility = True
            elif v > 0:
                infeasible.append(f"{c.label} {STRATEGY_LABELS[st]} {v:.1f}%")
    out.append(("table", ["case", "mi SD", "mi ST", "mi LC", "min SD", "min ST", "min LC",
                          "cost SD", "cost ST", "cost LC"], rows))
    out.append(("p", ("Mean route per strategy (SD shortest distance, ST shortest time, LC least "
                      "cost): length in miles, travel time in minutes, cost in US dollars.")))
    if infeasible:
        out.append(("p", "Routes infeasible without charging (share of pairs): "
                    + "; ".join(infeasible) + "."))
    elif not unknown_feasibility:
        out.append(("p", ("Every route of every case is feasible (no battery electric route "
                         "needs more energy than the battery holds).")))

    out.append(("h", 2, "Traffic composition and travel time"))
    out.append(("fig", "traffic_composition", captions["traffic_composition"]))
    out.append(("fig", "travel_time", captions["travel_time"]))

    # Sample trips.
    out.append(("h", 2, "Sample trips"))
    for fig_name, key in MAP_SAMPLES.items():
        sample = (result.samples or {}).get(key)
        heading = {"cv_hev": "Least-cost routes of different powertrains",
                   "phev_soc": "Least-cost routes at different states of charge"}[key]
        out.append(("h", 3, heading))
        if sample is None or not sample.routes:
            out.append(("missing", _missing_sample(result, key)))
            continue
        ends = f"from node {sample.origin} to node {sample.destination}"
        named = str(sample.origin) in sample.title and str(sample.destination) in sample.title
        out.append(("p", f"{sample.title}." if named else f"{sample.title}: {ends}."))
        out.append(("fig", fig_name, captions[fig_name]))
        out.extend(_sample_tables(sample))

    # SOC study.
    out.append(("h", 2, "State of charge"))
    out.append(("p", (
        "For a plug-in vehicle studied at several initial states of charge, the share of pairs "
        "whose least-cost route at the highest state of charge (the reference) costs strictly "
        "more at the lower one than the lower one's own least-cost route: the route must change "
        "when the battery holds less.")))
    paper = _paper(result)
    rows = []
    for vehicle, study in (s.get("soc_study") or {}).items():
        ref = _num((study or {}).get("reference_soc"))
        for key, value in ((study or {}).get("changed_pct") or {}).items():
            paper_v = math.nan
            if vehicle == "PHEV20" and abs(ref - 0.9) < 1e-9:
                paper_v = _num(_soc_key_match(paper.get("soc_changed_pct") or {}, _num(key)))
            rows.append([vehicle, _soc_pct(ref), _soc_pct(key), _pct(value), _paper_pct(paper_v)])
    if rows:
        out.append(("table", ["vehicle", "reference SOC", "SOC", "pairs changed", "paper"], rows))
        out.extend(("p", text) for text in _soc_reach(result))
    else:
        out.append(("missing", "No vehicle was studied at more than one state of charge."))

    out.extend(_paper_blocks(result))
    return out


def _soc_reach(result: StudyResult) -> list[str]:
    """For each plug-in case below its vehicle's top SOC: how far the battery reaches against
    how long the trips are (a state of charge can only change routes the battery does not
    cover)."""
    top = _reference_socs(result.cases)
    dist = _column(result, "cost_distance_mi")
    gal = _column(result, "cost_gal")
    out = []
    for case, rows in zip(result.cases, _case_rows(result)):
        v = case.vehicle
        if not v.uses_battery or _is_reference(case, top) or v.mi_per_kwh is None:
            continue
        usable = v.usable_energy_kwh(case.soc)
        lo, hi = usable * float(np.min(v.mi_per_kwh)), usable * float(np.max(v.mi_per_kwh))
        text = (f"At {case.soc:.0%} the {v.name} has {usable:.2f} kWh usable, "
                f"{lo:.1f}–{hi:.1f} mi on electricity (by traffic class)")
        if dist is not None and len(rows) and np.any(rows):
            d = dist[rows].astype(float)
            text += (f"; its least-cost trips here average {np.mean(d):.2f} mi and the longest "
                     f"is {np.max(d):.2f} mi")
            if gal is not None:
                share = 100.0 * float(np.mean(gal[rows].astype(float) > 0))
                text += f", and {share:.1f}% of them need gasoline"
        out.append(text + ".")
    return out


def _sample_tables(sample: Sample) -> list[tuple]:
    """The sample's routes, and each route's cost for each vehicle state among the sample's."""
    routes = list(sample.routes.items())
    rows = []
    for label, r in routes:
        rows.append([label, f"{r.vehicle.name}" + (f" @ {r.soc:.0%}" if r.vehicle.uses_battery
                                                   else ""),
                     f"{r.distance_mi:.2f}", f"{60 * r.time_h:.1f}", f"${r.cost_usd:.4f}",
                     f"{r.electricity_kwh:.3f}", f"{r.gasoline_gal:.4f}",
                     " / ".join(f"{r.distance_by_traffic_mi.get(c, 0.0):.2f}" for c in CLASSES),
                     str(len(r.segments))])
    out: list[tuple] = [("table", ["route", "priced for", "mi", "min", "cost", "kWh", "gal",
                                   "low / avg / heavy mi", "segments"], rows)]
    states: list[tuple[Any, float]] = []
    seen: set[tuple[str, float]] = set()
    for _, r in routes:
        key = (r.vehicle.name, r.soc if r.vehicle.uses_battery else 0.0)
        if key not in seen:
            seen.add(key)
            states.append((r.vehicle, r.soc))
    if len(states) > 1:
        head = ["route"] + [v.name + (f" @ {soc:.0%}" if v.uses_battery else "")
                            for v, soc in states]
        rows = []
        for label, r in routes:
            row = [label]
            for v, soc in states:
                p = price_route(r.net, r.segments, v, soc, r.prices, objective=r.objective,
                                origin=r.origin)
                row.append(f"${p.cost_usd:.4f}" + ("" if p.feasible else " (infeasible)"))
            rows.append(row)
        out.append(("p", ("Each route priced for each vehicle and state of charge of the "
                         "sample (a route's own column repeats its cost above):")))
        out.append(("table", head, rows))
    return out


def _paper_blocks(result: StudyResult) -> list[tuple]:
    paper = _paper(result)
    s = result.summary or {}
    top = _reference_socs(result.cases)
    cv = [c for c in result.cases if c.vehicle.kind == CONVENTIONAL and _is_reference(c, top)]
    el = [c for c in result.cases if c.vehicle.kind != CONVENTIONAL and _is_reference(c, top)]

    def measured(cases: list[Case], block: str, key: str) -> str:
        vals = [(c, _get(_metrics(result, c), block, key)) for c in cases]
        vals = [(c, v) for c, v in vals if math.isfinite(v)]
        if not vals:
            return "—"
        if len(vals) == 1:
            return _pct(vals[0][1])
        nums = [v for _, v in vals]
        return (f"{min(nums):.1f}–{max(nums):.1f}% (mean {sum(nums) / len(nums):.1f}%; "
                + ", ".join(f"{c.label} {v:.1f}%" for c, v in vals) + ")")

    sd, st = "vs_shortest_distance", "vs_shortest_time"
    pd = paper.get("vs_shortest_distance") or {}
    rows = []
    for group, cases in (("CV", cv), ("electrified", el)):
        who = "CV" if group == "CV" else "electrified vehicles"
        for key, what in (("changed_pct", "pairs changed"),
                          ("avg_saving_pct", "average saving on changed pairs"),
                          ("max_saving_pct", "maximum saving")):
            rows.append([f"{who}: {what}, against shortest distance",
                         _paper_pct(_get(pd, group, key)), measured(cases, sd, key)])
    pt = paper.get("vs_shortest_time_changed_pct") or {}
    rows.append(["CV: pairs changed, against shortest time", _paper_pct(_get(pt, "CV")),
                 measured(cv, st, "changed_pct")])
    rows.append(["electrified vehicles: pairs changed, against shortest time",
                 _paper_pct(_get(pt, "electrified")), measured(el, st, "changed_pct")])
    soc = (s.get("soc_study") or {}).get("PHEV20") or {}
    ref = _num(soc.get("reference_soc"))
    for key, value in (paper.get("soc_changed_pct") or {}).items():
        got = _soc_key_match(soc.get("changed_pct") or {}, _num(key))
        ref_text = _soc_pct(ref if math.isfinite(ref) else 0.9)
        rows.append([f"PHEV20: pairs whose route changes, SOC {ref_text} → {_soc_pct(key)}",
                     _paper_pct(value), _pct(got)])
    info = _network_info(result)
    kind = _traffic_kind(result)
    traffic_here = (f"{kind} traffic (see the network's provenance above)" if kind
                    else f"traffic from {info.get('traffic') or 'an unrecorded source'}")
    el_names = ", ".join(c.label for c in el) or "none"
    sampled = " and only a sample of origins" if s.get("sampled") else ""
    return [
        ("h", 2, "The paper's numbers beside the measured ones"),
        ("table", ["quantity", "paper (Shanghai)", "measured (this network)"], rows),
        ("p", (f"The paper's electrified vehicles are compared with each electrified case here "
               f"at its highest state of charge ({el_names}): the range over them, their mean "
               f"and each value. The paper gives one number per group (read from its Fig. 4 "
               f"and text).")),
        ("p", (
            "Why they may differ: the paper's network is a part of Shanghai with 352 nodes and "
            "615 segments (61,776 origin-destination pairs), with traffic mapped from Google "
            f"Maps' historical data for one Monday morning; this study runs on {info.get('nodes')} "
            f"nodes and {info.get('segments')} segments with a different street pattern"
            f"{sampled}, and with {traffic_here}. How many routes change depends strongly on how "
            "much cheaper the alternatives in lighter or heavier traffic are on a given street "
            "grid and on how the traffic classes are laid out on it. The route-choice set "
            "differs too: here the least-cost route is the exact optimum over all routes of the "
            "network, and a pair counts as changed only when that route is strictly cheaper "
            "(relative tolerance 1e-9), so ties are not changes; the paper does not say how it "
            "treated ties or equal-cost alternatives. Finally, the paper's numbers are rounded "
            "(its text says about 80% and 60% where the figure reads 81% and 58%), and its "
            "electrified group pools several vehicles.")),
    ]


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


def render_markdown(result: StudyResult, figures: Mapping[str, Path]) -> str:
    """The report as Markdown (``report.md``), each image by its file name relative to the
    report, so the report belongs in the figures' folder."""
    lines: list[str] = []
    fig_no = 0
    for block in _blocks(result):
        kind = block[0]
        if kind == "h":
            lines += ["#" * block[1] + " " + _md_text(block[2]), ""]
        elif kind == "p":
            lines += [_md_text(block[1], line=True), ""]
        elif kind == "note":
            lines += ["> **" + _md_text(block[1]) + "**", ""]
        elif kind == "missing":
            lines += ["> " + _md_text(block[1]), ""]
        elif kind == "ul":
            lines += ["- " + _md_text(item) for item in block[1]] + [""]
        elif kind == "table":
            headers, rows = block[1], block[2]
            lines.append("| " + " | ".join(_md_text(h) for h in headers) + " |")
            lines.append("|" + "|".join("---" for _ in headers) + "|")
            lines += ["| " + " | ".join(_md_text(c) for c in row) + " |" for row in rows]
            lines.append("")
        elif kind == "fig":
            name, caption = block[1], block[2]
            path = figures.get(name)
            if path is None:
                lines += [f"> Figure {_md_text(name)} was not drawn.", ""]
                continue
            fig_no += 1
            lines += [f"![{_md_text(caption)}]({Path(path).name})", "",
                      f"*Figure {fig_no}. {_md_text(caption)}*", ""]
    return "\n".join(lines).rstrip() + "\n"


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
""".strip()


def _h(text: Any) -> str:
    return html.escape(str(text), quote=True)


def render_html(result: StudyResult, figures: Mapping[str, Path]) -> str:
    """The report as one self-contained HTML page (``report.html``): every figure embedded as a
    base64 data URI, no scripts and nothing loaded from elsewhere."""
    blocks = _blocks(result)
    title = blocks[0][2] if blocks and blocks[0][0] == "h" else "VPCRO study"
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             '<meta name="viewport" content="width=device-width, initial-scale=1">',
             f"<title>{_h(title)}</title>", f"<style>\n{_CSS}\n</style>", "</head>", "<body>"]
    fig_no = 0
    for block in blocks:
        kind = block[0]
        if kind == "h":
            parts.append(f"<h{block[1]}>{_h(block[2])}</h{block[1]}>")
        elif kind == "p":
            parts.append(f"<p>{_h(block[1])}</p>")
        elif kind == "note":
            parts.append(f'<p class="note">{_h(block[1])}</p>')
        elif kind == "missing":
            parts.append(f'<p class="missing">{_h(block[1])}</p>')
        elif kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_h(i)}</li>" for i in block[1]) + "</ul>")
        elif kind == "table":
            headers, rows = block[1], block[2]
            parts.append("<table><thead><tr>" + "".join(f"<th>{_h(x)}</th>" for x in headers)
                         + "</tr></thead><tbody>"
                         + "".join("<tr>" + "".join(f"<td>{_h(c)}</td>" for c in row) + "</tr>"
                                   for row in rows)
                         + "</tbody></table>")
        elif kind == "fig":
            name, caption = block[1], block[2]
            path = figures.get(name)
            if path is None:
                parts.append(f'<p class="missing">Figure {_h(name)} was not drawn.</p>')
                continue
            fig_no += 1
            data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
            parts.append(f'<figure id="{_h(name)}"><img src="data:image/png;base64,{data}" '
                         f'alt="{_h(caption)}"><figcaption>Figure {fig_no}. {_h(caption)}'
                         f"</figcaption></figure>")
    parts += ["</body>", "</html>"]
    return "\n".join(parts) + "\n"
