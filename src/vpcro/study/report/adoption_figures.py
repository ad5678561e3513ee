"""The adoption report's figures, as PNG files: money and time, per powertrain, the surviving
saving and the road by class against the adoption level, and a map of where congestion moves.

Each reads an adoption study's ``summary.json`` (a dict, checked by ``adoption.check_summary``)
and, for the map, the network; drawn as the study's figures are (``figures``: matplotlib's
object-oriented API on the Agg canvas, its default style, no ``Software`` tag), and each written
whole or not at all.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..._io import atomic_write_bytes
from ...core.traffic import CLASSES
from .figures import (
    DIRECTION_GAP_PT,
    DPI,
    PAPER_COLOUR,
    TRAFFIC_COLOURS,
    _driving_side,
    _new_figure,
    _style,
)
from .numbers import number

__all__ = ["ADOPTION_FIGURES", "adopter_count", "changed_by_level", "group_value", "powertrains",
           "write_adoption_figures"]

#: Figure names (file stem) in report order.
ADOPTION_FIGURES: tuple[str, ...] = ("adoption_money_time", "adoption_powertrains",
                                     "adoption_savings", "adoption_classes", "adoption_map")

GROUPS = ("fleet", "adopters", "others")
GROUP_COLOURS = {"fleet": "#222222", "adopters": "#d81b9a", "others": "#1f5fbf"}
GROUP_MARKERS = {"fleet": "o", "adopters": "D", "others": "s"}
HEAVIER_COLOUR, LIGHTER_COLOUR = TRAFFIC_COLOURS["heavy"], TRAFFIC_COLOURS["low"]
NETWORK_GREY = "#b4b4b4"
POWERTRAIN_COLOURS = ("#222222", "#8e44ad", "#1f5fbf", "#00a0b0", "#2e9e44", "#f0a202",
                      "#d62728", "#7f5a2b")
LEVEL_AXIS = "adoption level (% of trips on least-cost routes)"


def group_value(group: Mapping[str, Any] | None, key: str) -> float:
    """A group's figure, NaN (not drawn) for a group with no trips or no such figure.

    Parameters
    ----------
    group : mapping or None
        A ``fleet`` / ``adopters`` / ``others`` entry of the summary.
    key : str

    Returns
    -------
    float
    """
    if not group or not number(group.get("trips")) > 0:
        return math.nan
    return number(group.get(key))


def adopter_count(entry: Mapping[str, Any]) -> Any:
    """A level's number of adopters: its ``adopters`` group's trips (the count, where a
    summary gives ``adopters`` as a number or as ``adopters_count``)."""
    group = entry.get("adopters")
    if isinstance(group, Mapping):
        return group.get("trips")
    return entry.get("adopters_count", group)


def powertrains(summary: Mapping[str, Any]) -> list[str]:
    """The names ``by_powertrain`` uses, in the order of the levels' entries (the fleet's
    vehicle names where no level has any)."""
    names: list[str] = []
    for e in summary["per_level"]:
        names += [v for v in e.get("by_powertrain") or {} if v not in names]
    return names or [str(f["vehicle"]) for f in summary.get("fleet") or ()]


def changed_by_level(entry: Mapping[str, Any]) -> tuple[list[dict], list[dict]]:
    """A level's changed segments split into those now heavier and those now lighter.

    Parameters
    ----------
    entry : mapping
        One ``per_level`` entry.

    Returns
    -------
    (heavier, lighter) : list of dict
    """
    rank = {c: i for i, c in enumerate(CLASSES)}
    heavier, lighter = [], []
    for c in entry.get("changed_segments") or ():
        (heavier if rank[c["to"]] > rank[c["from"]] else lighter).append(c)
    return heavier, lighter


def _level_axis(ax, levels: Sequence[float]) -> None:
    ax.set_xticks(levels, [f"{x:g}%" for x in levels])
    span = (max(levels) - min(levels)) or 1.0
    ax.set_xlim(min(levels) - 0.04 * span, max(levels) + 0.04 * span)
    ax.set_xlabel(LEVEL_AXIS)
    ax.grid(color="#dddddd", lw=0.6)


def _levels(summary: Mapping[str, Any]) -> tuple[list[dict], list[float]]:
    entries = sorted(summary["per_level"], key=lambda e: number(e["level"]))
    return entries, [number(e["level"]) for e in entries]


def _fig_money_time(summary: Mapping[str, Any]):
    from matplotlib.lines import Line2D

    entries, levels = _levels(summary)
    fig = _new_figure(10.0, 4.2)
    axes = fig.subplots(1, 2)
    for ax, key, label in ((axes[0], "mean_money_usd", "mean money per trip (USD)"),
                           (axes[1], "mean_time_min", "mean time per trip (min)")):
        for g in GROUPS:
            ys = [group_value(e.get(g), key) for e in entries]
            ax.plot(levels, ys, color=GROUP_COLOURS[g], marker=GROUP_MARKERS[g], ms=5, lw=1.6)
        ax.set_ylabel(label)
        _level_axis(ax, levels)
    fig.legend(handles=[Line2D([], [], color=GROUP_COLOURS[g], marker=GROUP_MARKERS[g],
                               label=g) for g in GROUPS],
               loc="outside lower center", ncol=3, frameon=False)
    fig.suptitle("Money and time per trip against the adoption level", fontweight="bold")
    return fig


def _fig_powertrains(summary: Mapping[str, Any]):
    from matplotlib.lines import Line2D

    entries, levels = _levels(summary)
    vehicles = powertrains(summary)
    colours = {v: POWERTRAIN_COLOURS[i % len(POWERTRAIN_COLOURS)] for i, v in enumerate(vehicles)}
    fig = _new_figure(11.0, 4.2)
    axes = fig.subplots(1, 3, sharey=True)
    for ax, g in zip(axes, GROUPS):
        for v in vehicles:
            ys = [group_value((e.get("by_powertrain") or {}).get(v, {}).get(g), "mean_money_usd")
                  for e in entries]
            ax.plot(levels, ys, color=colours[v], marker="o", ms=4, lw=1.4)
        ax.set_title(g, loc="left")
        _level_axis(ax, levels)
    axes[0].set_ylabel("mean money per trip (USD)")
    fig.legend(handles=[Line2D([], [], color=colours[v], marker="o", label=v) for v in vehicles],
               loc="outside lower center", ncol=min(len(vehicles), 8) or 1, frameon=False)
    fig.suptitle("Mean money per trip of each vehicle against the adoption level",
                 fontweight="bold")
    return fig


def _fig_savings(summary: Mapping[str, Any]):
    entries, levels = _levels(summary)
    saving = [group_value(_as_group(e), "pct") for e in entries]
    fixed = [group_value(_as_group(e), "fixed_traffic_pct") for e in entries]
    survives = np.array([group_value(_as_group(e), "survives_pct") for e in entries])
    fig = _new_figure(10.0, 4.2)
    ax, sx = fig.subplots(1, 2)
    ax.plot(levels, fixed, color=PAPER_COLOUR, ls="--", marker="o", ms=5, lw=1.6,
            label="one driver, fixed traffic (level 0's)")
    ax.plot(levels, saving, color=GROUP_COLOURS["adopters"], marker="D", ms=5, lw=1.6,
            label="adopters, on the level's traffic")
    ax.set_ylabel("saving against shortest time (% of cost)")
    ax.legend(loc="best", frameon=False)
    _level_axis(ax, levels)
    width = 0.6 * min((np.diff(levels).min() if len(levels) > 1 else 10.0), 10.0)
    drawn = np.isfinite(survives)
    bars = sx.bar(np.array(levels)[drawn], survives[drawn], width=width,
                  color=GROUP_COLOURS["adopters"], alpha=0.8, zorder=2)
    for b, v in zip(bars, survives[drawn]):
        sx.annotate(f"{v:.0f}%", (b.get_x() + b.get_width() / 2, v), xytext=(0, 2),
                    textcoords="offset points", ha="center", va="bottom" if v >= 0 else "top",
                    fontsize=7.5)
    sx.axhline(100, color=PAPER_COLOUR, ls="--", lw=1.0)
    sx.axhline(0, color="black", lw=0.8)
    top = max([100.0, *survives[drawn]]) * 1.15
    sx.set_ylim(min([0.0, *survives[drawn]]) * 1.15, top)
    sx.set_ylabel("one-driver saving that survives (%)")
    _level_axis(sx, levels)
    fig.suptitle("How much of the one-driver saving survives", fontweight="bold")
    return fig


def _as_group(entry: Mapping[str, Any]) -> dict[str, Any]:
    """A level's ``adopter_savings`` as a group (``group_value`` reads it): with its adopters'
    trips, so that a level without adopters is not drawn."""
    return {**(entry.get("adopter_savings") or {}), "trips": adopter_count(entry)}


def _fig_classes(summary: Mapping[str, Any]):
    from matplotlib.patches import Patch

    entries, levels = _levels(summary)
    fig = _new_figure(10.0, 4.2)
    ax, cx = fig.subplots(1, 2)
    for c in CLASSES:
        ys = [number((e.get("classes") or {}).get(c)) for e in entries]
        ax.plot(levels, ys, color=TRAFFIC_COLOURS[c], marker="o", ms=5, lw=1.6, label=c)
    ax.set_ylabel("road (km)")
    ax.legend(loc="best", frameon=False, title="traffic class")
    _level_axis(ax, levels)
    split = [changed_by_level(e) for e in entries]
    heavier = np.array([len(h) for h, _ in split], dtype=float)
    lighter = np.array([len(x) for _, x in split], dtype=float)
    width = 0.6 * min((np.diff(levels).min() if len(levels) > 1 else 10.0), 10.0)
    cx.bar(levels, heavier, width=width, color=HEAVIER_COLOUR, zorder=2)
    cx.bar(levels, lighter, width=width, bottom=heavier, color=LIGHTER_COLOUR, zorder=2)
    for x, h, low in zip(levels, heavier, lighter):
        cx.annotate(f"{h + low:.0f}", (x, h + low), xytext=(0, 2), textcoords="offset points",
                    ha="center", va="bottom", fontsize=7.5)
    cx.set_ylim(0, max(1.0, float((heavier + lighter).max(initial=0.0))) * 1.15)
    cx.set_ylabel("segments in another class than at level 0")
    cx.legend(handles=[Patch(color=HEAVIER_COLOUR, label="heavier"),
                       Patch(color=LIGHTER_COLOUR, label="lighter")], loc="upper left",
              frameon=False)
    _level_axis(cx, levels)
    fig.suptitle("Road by traffic class, and the segments that change class", fontweight="bold")
    return fig


def _segment_lines(net, segments: np.ndarray) -> list[np.ndarray]:
    coords, start = net.segment_coordinates()
    return [np.asarray(coords[start[s]:start[s + 1], :2], dtype=float) for s in segments]


def _draw_changes(ax, net, fig, entry: Mapping[str, Any] | None, lw: float) -> None:
    """The network in grey, and ``entry``'s changed segments over it, each direction of a
    two-way road on its own side (as the study's maps draw them) so that each shows."""
    from matplotlib.collections import LineCollection

    n = max(net.n_nodes, 1)
    tail, head = np.asarray(net.tail, np.int64), np.asarray(net.head, np.int64)
    two_way = np.isin(head * n + tail, tail * n + head)
    everything = np.arange(net.n_segments)
    layers = [(everything, NETWORK_GREY, 0.5 * lw, 1)]
    if entry is not None:
        heavier, lighter = changed_by_level(entry)
        for found, colour, z in ((lighter, LIGHTER_COLOUR, 2), (heavier, HEAVIER_COLOUR, 3)):
            layers.append((np.array([c["segment"] for c in found], dtype=np.int64), colour,
                           1.8 * lw, z))
    for segments, colour, width, z in layers:
        # A changed line is wide: each direction a little more than half its width off the
        # centre line, so that a road heavier one way and lighter the other shows both.
        beside = ax.transData + _driving_side(max(DIRECTION_GAP_PT / 2.0, 0.6 * width),
                                              fig.dpi_scale_trans)
        for shifted in (False, True):
            chosen = segments[two_way[segments] == shifted] if len(segments) else segments
            if not len(chosen):
                continue
            ax.add_collection(LineCollection(
                _segment_lines(net, chosen), colors=colour, linewidths=width, zorder=z,
                capstyle="round", transform=beside if shifted else ax.transData),
                autolim=False)


def _map_view(ax, net, coslat: float) -> None:
    w, s, e, n = net.bbox or (0.0, 0.0, 1.0, 1.0)
    pad_x, pad_y = 0.03 * ((e - w) or 1e-3), 0.03 * ((n - s) or 1e-3)
    ax.set_xlim(w - pad_x, e + pad_x)
    ax.set_ylim(s - pad_y, n + pad_y)
    ax.set_aspect(1.0 / coslat)
    ax.set_xticks([])
    ax.set_yticks([])


def _fig_map(summary: Mapping[str, Any], net):
    from matplotlib.lines import Line2D

    entries, levels = _levels(summary)
    base = levels[0]
    later = [e for e in entries if number(e["level"]) > base]
    w, s, e, n = net.bbox or (0.0, 0.0, 1.0, 1.0)
    coslat = max(math.cos(math.radians((s + n) / 2.0)), 1e-6)
    ratio = float(np.clip(((n - s) or 1e-3) / (((e - w) or 1e-3) * coslat), 0.4, 1.6))
    small = len(later) > 1
    width = 10.0
    main_h = min(width * 0.8 * ratio, 8.5)
    small_h = width / max(len(later), 1) * ratio if small else 0.0
    fig = _new_figure(width, main_h + small_h + 0.9)
    if small:
        gs = fig.add_gridspec(2, len(later), height_ratios=[main_h, small_h])
        ax = fig.add_subplot(gs[0, :])
    else:
        ax = fig.add_subplot(1, 1, 1)
    top = entries[-1] if later else None
    _draw_changes(ax, net, fig, top, lw=1.6)
    _map_view(ax, net, coslat)
    title = (f"At {levels[-1]:g}% adoption, against {base:g}%" if top is not None
             else f"Only level {base:g}%: nothing to compare")
    ax.set_title(title, loc="left", fontweight="bold")
    heavier, lighter = changed_by_level(top) if top is not None else ([], [])
    fig.legend(handles=[Line2D([], [], color=HEAVIER_COLOUR, lw=2.5,
                              label=f"heavier ({len(heavier)} segments)"),
                       Line2D([], [], color=LIGHTER_COLOUR, lw=2.5,
                              label=f"lighter ({len(lighter)} segments)"),
                       Line2D([], [], color=NETWORK_GREY, lw=1.2, label="unchanged")],
               loc="outside lower center", ncol=3, frameon=False)
    attribution = str((net.metadata or {}).get("attribution") or "")
    if attribution:
        ax.text(0.995, 0.006, attribution, transform=ax.transAxes, ha="right", va="bottom",
                fontsize=7, color="#333333", zorder=5,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.85, "pad": 1.5})
    if small:
        for k, entry in enumerate(later):
            sub = fig.add_subplot(gs[1, k])
            _draw_changes(sub, net, fig, entry, lw=0.9)
            _map_view(sub, net, coslat)
            h, low = changed_by_level(entry)
            sub.set_title(f"{number(entry['level']):g}%: {len(h)} heavier, {len(low)} lighter",
                          fontsize=8)
    fig.suptitle("Where congestion moves", fontweight="bold")
    return fig


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None}, facecolor="white")
    return buf.getvalue()


def write_adoption_figures(summary: Mapping[str, Any], net, folder: str | Path
                           ) -> dict[str, Path]:
    """Draw the adoption report's figures into ``folder`` as PNG files.

    Parameters
    ----------
    summary : mapping
        An adoption study's summary, already checked.
    net : Network
        The network it was computed on (the map's geometry).
    folder : str or Path
        Where they go (beside ``summary.json``).

    Returns
    -------
    dict of str to Path
        Figure name (``ADOPTION_FIGURES``) -> its file, in report order.
    """
    folder = Path(folder)
    drawings: dict[str, Callable[[], Any]] = {
        "adoption_money_time": lambda: _fig_money_time(summary),
        "adoption_powertrains": lambda: _fig_powertrains(summary),
        "adoption_savings": lambda: _fig_savings(summary),
        "adoption_classes": lambda: _fig_classes(summary),
        "adoption_map": lambda: _fig_map(summary, net),
    }
    out = {}
    for name in ADOPTION_FIGURES:
        with _style():
            data = _png(drawings[name]())
        out[name] = folder / f"{name}.png"
        atomic_write_bytes(out[name], data)
    return out
