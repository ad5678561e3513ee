"""The adoption study's report: ``report.md`` and ``report.html`` with their figures, beside the
study's ``summary.json``, from that summary and the network alone.

The document is made of the study report's ``blocks`` and written by its renderer
(``render.markdown``, ``render.html_page``: the page embeds its figures and loads nothing, so
it stands alone), in the words of ``adoption_prose`` and the number formats of ``numbers``. It
computes no figure of its own beyond reading the summary's: differences between levels, and the
network's facts about the changed segments (their nodes and streets).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from ..._errors import VpcroError
from ..._io import atomic_write_text, check_document, read_document
from ...core.traffic import CLASSES
from ...formats.traffic_data import DEFAULT_THRESHOLDS
from ..adoption.summary import FORMAT, VERSION
from . import adoption_prose as prose
from .adoption_cells import (
    beyond_cell as _beyond_cell,
    beyond_noise as _beyond_noise,
    cell as _cell,
    change_pct as _change_pct,
    changed_km as _changed_km,
    count as _count,
    level as _level,
    floor_of as _noise,
    minutes as _minutes,
    residual as _residual,
    savings as _savings,
    signed as _signed,
    signed_pct as _signed_pct,
    noise_reading,
)
from .adoption_figures import (
    adopter_count,
    changed_by_level,
    group_value,
    powertrains,
    write_adoption_figures,
)
from .blocks import Block, Bullets, Figure, Heading, Missing, Note, Paragraph, table
from .numbers import DASH, fixed, number, pct, soc_pct, usd
from .render import html_page, markdown

__all__ = ["FORMAT", "VERSION", "build_adoption_document", "check_summary", "load_summary",
           "write_report"]

#: How many of the highest level's changed segments the report lists.
CHANGED_LISTED = 12


# --- the summary


def check_summary(summary: Any, where: str = "summary") -> None:
    """Refuse, in one line, what is not an adoption study's summary of this version.

    Parameters
    ----------
    summary : Any
        The parsed ``summary.json``.
    where : str
        What to name in the message (the file).

    Raises
    ------
    VpcroError
        Naming the field that is wrong: ``format``, ``version``, ``per_level`` or one of its
        levels' figures the report reads.
    """
    check_document(dict(summary) if isinstance(summary, Mapping) else summary, where,
                   "an adoption study's summary", FORMAT, VERSION)
    entries = summary.get("per_level")
    if not isinstance(entries, list) or not entries:
        raise VpcroError(f"{where}: per_level must be a non-empty list of levels")
    seen = set()
    for i, e in enumerate(entries):
        at = f"{where}: per_level[{i}]"
        if not isinstance(e, Mapping):
            raise VpcroError(f"{at}: not an object")
        level = number(e.get("level"))
        if not 0 <= level <= 100:
            raise VpcroError(f"{at}: level {e.get('level')!r} is not a percentage 0-100")
        if level in seen:
            raise VpcroError(f"{at}: level {level:g} is given twice")
        seen.add(level)
        for g in ("fleet", "adopters", "others"):
            if not isinstance(e.get(g), Mapping) or not number(e[g].get("trips")) >= 0:
                raise VpcroError(f"{at}.{g}: missing, or without a count of trips")
        if not number(adopter_count(e)) >= 0:
            raise VpcroError(f"{at}: no count of adopters")
        classes = e.get("classes")
        if not isinstance(classes, Mapping) or any(
                not number(classes.get(c)) >= 0 for c in CLASSES):
            raise VpcroError(f"{at}.classes: km of road per class ({', '.join(CLASSES)}) "
                             f"expected")
        changed = e.get("changed_segments", [])
        if not isinstance(changed, list):
            raise VpcroError(f"{at}.changed_segments: a list expected")
        for j, c in enumerate(changed):
            if (not isinstance(c, Mapping) or c.get("from") not in CLASSES
                    or c.get("to") not in CLASSES or not isinstance(c.get("segment"), int)):
                raise VpcroError(f"{at}.changed_segments[{j}]: a segment index and its classes "
                                 f"from and to ({', '.join(CLASSES)}) expected")


def load_summary(path: str | Path) -> dict[str, Any]:
    """Read and check an adoption study's ``summary.json``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict

    Raises
    ------
    VpcroError
        Unreadable, not JSON, or not an adoption study's summary (``check_summary``).
    """
    summary, _ = read_document(path, "an adoption study's summary", FORMAT, VERSION)
    check_summary(summary, str(path))
    return summary


def _check_network(summary: Mapping[str, Any], net) -> None:
    for e in summary["per_level"]:
        for c in e.get("changed_segments") or ():
            if not 0 <= c["segment"] < net.n_segments:
                raise VpcroError(
                    f"summary: per_level level {number(e['level']):g}: changed segment "
                    f"{c['segment']} is not a segment of the network ({net.n_segments} "
                    f"segments): the summary is of another network")


# --- the document


def build_adoption_document(summary: Mapping[str, Any], net) -> list[Block]:
    """The adoption report, block by block.

    Parameters
    ----------
    summary : mapping
        An adoption study's summary (``check_summary``).
    net : Network
        The network it was computed on.

    Returns
    -------
    list of Block
        A title and what was computed; the levels at a glance and their reading; money and
        time, per powertrain, the surviving saving, where congestion moves, convergence;
        beside the paper; the honest limits; the network, scenario and fleet.
    """
    entries = sorted(summary["per_level"], key=lambda e: number(e["level"]))
    network = summary.get("network") or {}
    name = str(network.get("name") or (net.metadata or {}).get("name") or prose.UNNAMED_NETWORK)
    scenario = summary.get("scenario") or {}
    out: list[Block] = [
        Heading(1, prose.TITLE.format(name=name)), Paragraph(prose.INTRO),
        Paragraph(prose.SCOPE.format(
            scenario=scenario.get("name") or DASH, trips=_count(scenario.get("trips")),
            begin=scenario.get("begin") or DASH, end=scenario.get("end") or DASH,
            sumo=scenario.get("sumo_version") or DASH, period=summary.get("period") or DASH,
            levels=", ".join(_level(e["level"]) for e in entries),
            seed=summary.get("seed", DASH), fleet_source=summary.get("fleet_source") or DASH)),
        Note(prose.NOT_MEASURED)]
    noise = _noise(summary)
    out += _glance_blocks(entries, noise)
    out += _noise_blocks(entries, noise)
    out += _money_blocks(entries)
    out += _powertrain_blocks(summary, entries)
    out += _savings_blocks(entries)
    out += _congestion_blocks(entries, net)
    out += _convergence_blocks(summary, entries)
    out += _paper_blocks(entries, noise)
    out += _limits_blocks(summary, net)
    out += _provenance_blocks(summary, net, name)
    return out


def _glance_blocks(entries: Sequence[Mapping[str, Any]],
                   noise: Mapping[str, Any] | None) -> list[Block]:
    rows = []
    for e in entries:
        s = _savings(e)
        rows.append([_level(e["level"]), _count(adopter_count(e)),
                     _cell(e["fleet"], "mean_money_usd", usd),
                     _cell(e["fleet"], "mean_time_min", _minutes),
                     _cell(s, "pct", pct), _cell(s, "fixed_traffic_pct", pct),
                     _cell(s, "survives_pct", pct),
                     fixed(e["classes"]["heavy"], 1),
                     str(len(e.get("changed_segments") or ())),
                     _beyond_cell(_beyond_noise(e, entries[0], noise))])
    out: list[Block] = [Heading(2, prose.GLANCE_HEADING), table(prose.GLANCE_COLUMNS, rows),
                        Paragraph(prose.GLANCE_KEY)]
    if len(entries) < 2:
        return out + [Paragraph(prose.ONE_LEVEL)]
    base, top = entries[0], entries[-1]
    s = _savings(top)
    saving = (prose.READING_SAVING.format(
        saving=pct(s.get("pct")), fixed=pct(s.get("fixed_traffic_pct")),
        survives=pct(s.get("survives_pct")))
        if math.isfinite(group_value(s, "pct")) else prose.READING_NO_SAVING)
    fb, ft = base["fleet"], top["fleet"]
    out.append(Paragraph(prose.READING.format(
        top=_level(top["level"]), base=_level(base["level"]),
        money_top=_cell(ft, "mean_money_usd", usd), money_base=_cell(fb, "mean_money_usd", usd),
        money_change=_signed_pct(group_value(ft, "mean_money_usd"),
                                 group_value(fb, "mean_money_usd")),
        time_top=_cell(ft, "mean_time_min", _minutes),
        time_base=_cell(fb, "mean_time_min", _minutes),
        time_change=_signed_pct(group_value(ft, "mean_time_min"),
                                group_value(fb, "mean_time_min")),
        saving=saving, heavy_top=fixed(top["classes"]["heavy"], 1),
        heavy_base=fixed(base["classes"]["heavy"], 1),
        changed=len(top.get("changed_segments") or ()), changed_km=fixed(_changed_km(top), 1))))
    return out


def _noise_blocks(entries: Sequence[Mapping[str, Any]],
                  noise: Mapping[str, Any] | None) -> list[Block]:
    out: list[Block] = [Heading(2, prose.NOISE_HEADING)]
    if noise is None:
        return out + [Missing(prose.NO_NOISE)]
    out.append(Paragraph(prose.NOISE.format(
        seed=noise.get("seed", DASH), changed=_count(noise.get("changed_segments")),
        changed_km=fixed(noise.get("changed_km"), 1),
        time=_signed(noise.get("mean_time_min_change"), 2, " min"),
        time_pct=_signed(noise.get("mean_time_min_change_pct"), 2, "%"),
        money=_signed(noise.get("mean_money_usd_change"), 4, " USD"),
        money_pct=_signed(noise.get("mean_money_usd_change_pct"), 2, "%"))))
    items = []
    for e in entries[1:]:
        beyond = _beyond_noise(e, entries[0], noise) or []
        verdict = (prose.NOISE_BEYOND.format(what=", ".join(prose.NOISE_WHAT[w] for w in beyond))
                   if beyond else prose.NOISE_WITHIN)
        items.append(prose.NOISE_LEVEL.format(
            level=_level(e["level"]),
            time_pct=_signed(_change_pct(e, entries[0], "mean_time_min"), 2, "%"),
            money_pct=_signed(_change_pct(e, entries[0], "mean_money_usd"), 2, "%"),
            changed=len(e.get("changed_segments") or ()), verdict=verdict))
    if items:
        out.append(Bullets(tuple(items)))
    return out


def _group_cells(group: Mapping[str, Any] | None) -> list[str]:
    return [_count((group or {}).get("trips")),
            _cell(group, "money_usd", lambda x: fixed(x, 2)),
            _cell(group, "mean_money_usd", usd),
            _cell(group, "time_h", lambda x: fixed(x, 1)),
            _cell(group, "mean_time_min", _minutes)]


def _money_blocks(entries: Sequence[Mapping[str, Any]]) -> list[Block]:
    rows = [[_level(e["level"]), prose.GROUP_LABELS[g], *_group_cells(e.get(g))]
            for e in entries for g in prose.GROUP_LABELS]
    return [Heading(2, prose.MONEY_HEADING),
            Figure("adoption_money_time", prose.CAPTIONS["adoption_money_time"]),
            table(prose.MONEY_COLUMNS, rows), Paragraph(prose.MONEY_KEY)]


def _powertrain_blocks(summary: Mapping[str, Any],
                       entries: Sequence[Mapping[str, Any]]) -> list[Block]:
    vehicles = powertrains(summary)
    rows = []
    for e in entries:
        for v in vehicles:
            groups = (e.get("by_powertrain") or {}).get(v) or {}
            rows.append([_level(e["level"]), v, _count((groups.get("fleet") or {}).get("trips")),
                         _cell(groups.get("fleet"), "mean_money_usd", usd),
                         _count((groups.get("adopters") or {}).get("trips")),
                         _cell(groups.get("adopters"), "mean_money_usd", usd),
                         _cell(groups.get("others"), "mean_money_usd", usd)])
    return [Heading(2, prose.POWERTRAIN_HEADING),
            Figure("adoption_powertrains", prose.CAPTIONS["adoption_powertrains"]),
            table(prose.POWERTRAIN_COLUMNS, rows), Paragraph(prose.POWERTRAIN_KEY)]


def _savings_blocks(entries: Sequence[Mapping[str, Any]]) -> list[Block]:
    rows = []
    for e in entries:
        s = _savings(e)
        rows.append([_level(e["level"]), _count(adopter_count(e)),
                     _cell(s, "usd", usd), _cell(s, "pct", pct),
                     _cell(s, "fixed_traffic_usd", usd),
                     _cell(s, "fixed_traffic_pct", pct), _cell(s, "survives_pct", pct)])
    return [Heading(2, prose.SAVINGS_HEADING),
            Figure("adoption_savings", prose.CAPTIONS["adoption_savings"]),
            table(prose.SAVINGS_COLUMNS, rows), Paragraph(prose.SAVINGS_KEY)]


def _node(net, s: int, end: str) -> str:
    i = int((net.tail if end == "tail" else net.head)[s])
    return str(net.node_ids[i])


def _street(net, s: int) -> str:
    try:
        props = net.segment_properties(s)
    except (IndexError, KeyError, ValueError):
        return DASH
    return str(props.get("name") or props.get("ref") or DASH)


def _congestion_blocks(entries: Sequence[Mapping[str, Any]], net) -> list[Block]:
    rows = []
    for e in entries:
        heavier, lighter = changed_by_level(e)
        rows.append([_level(e["level"]), *(fixed(e["classes"][c], 1) for c in CLASSES),
                     str(len(heavier) + len(lighter)), str(len(heavier)), str(len(lighter)),
                     fixed(_changed_km(e), 1)])
    out: list[Block] = [Heading(2, prose.CONGESTION_HEADING),
                        Figure("adoption_classes", prose.CAPTIONS["adoption_classes"]),
                        table(prose.CLASSES_COLUMNS, rows), Paragraph(prose.CLASSES_KEY),
                        Figure("adoption_map", prose.CAPTIONS["adoption_map"])]
    top = entries[-1]
    changed = sorted(top.get("changed_segments") or (),
                     key=lambda c: (-number(c.get("length_m")), c["segment"]))
    if not changed:
        return out + [Missing(prose.NO_CHANGED.format(level=_level(top["level"]),
                                                      base=_level(entries[0]["level"])))]
    out += [Paragraph(prose.CHANGED_TOP.format(level=_level(top["level"]))),
            table(prose.CHANGED_COLUMNS,
                  ([str(c["segment"]), _node(net, c["segment"], "tail"),
                    _node(net, c["segment"], "head"), _street(net, c["segment"]),
                    c["from"], c["to"], fixed(c.get("length_m"), 0)]
                   for c in changed[:CHANGED_LISTED]))]
    return out


def _convergence_blocks(summary: Mapping[str, Any],
                        entries: Sequence[Mapping[str, Any]]) -> list[Block]:
    conv = summary.get("convergence") or {}
    def last(e: Mapping[str, Any], key: str) -> str:
        history = e.get("history") or []
        return _residual(history[-1].get(key)) if history else DASH

    rows = [[_level(e["level"]), _count(e.get("iterations")), _residual(e.get("residual")),
             prose.YES if e.get("converged") else prose.NO,
             last(e, "best_route_changed"), last(e, "moved"),
             fixed((e.get("seconds") or {}).get("simulation"), 1),
             fixed((e.get("seconds") or {}).get("routing"), 1)] for e in entries]
    steps = [[_level(e["level"]), _count(h.get("iteration")), _residual(h.get("relative_gap")),
              _residual(h.get("best_route_changed")), _residual(h.get("moved"))]
             for e in entries if number(adopter_count(e)) > 0 for h in e.get("history") or ()]
    out: list[Block] = [
        Heading(2, prose.CONVERGENCE_HEADING),
        Paragraph(prose.CONVERGENCE.format(
            criterion=conv.get("criterion") or DASH, tolerance=_residual(conv.get("tolerance")),
            max_iterations=_count(conv.get("max_iterations")),
            damping=conv.get("damping") or DASH)),
        table(prose.CONVERGENCE_COLUMNS, rows), Paragraph(prose.CONVERGENCE_KEY)]
    if steps:
        out.append(table(prose.HISTORY_COLUMNS, steps))
    stuck = [_level(e["level"]) for e in entries if not e.get("converged")]
    if stuck:
        out.append(Note(prose.NOT_CONVERGED.format(
            max_iterations=_count(conv.get("max_iterations")), levels=", ".join(stuck))))
    else:
        out.append(Paragraph(prose.ALL_CONVERGED))
    total = number((summary.get("seconds") or {}).get("total"))
    if math.isfinite(total):
        out.append(Paragraph(prose.TOTAL_SECONDS.format(seconds=fixed(total, 0))))
    return out


def _paper_blocks(entries: Sequence[Mapping[str, Any]],
                  noise: Mapping[str, Any] | None) -> list[Block]:
    out: list[Block] = [Heading(2, prose.PAPER_HEADING), Paragraph(prose.PAPER_QUOTE)]
    adopting = [e for e in entries if math.isfinite(group_value(_savings(e), "survives_pct"))]
    if not adopting:
        return out + [Missing(prose.PAPER_NO_ADOPTERS)]
    low, top, base = adopting[0], adopting[-1], entries[0]
    out.append(Paragraph(prose.PAPER_ANSWER.format(
        low=_level(low["level"]), top=_level(top["level"]), base=_level(base["level"]),
        survives_low=pct(_savings(low)["survives_pct"]),
        survives_top=pct(_savings(top)["survives_pct"]),
        changed_low=len(low.get("changed_segments") or ()),
        changed_top=len(top.get("changed_segments") or ()),
        fleet_change=_signed_pct(group_value(top["fleet"], "mean_money_usd"),
                                 group_value(base["fleet"], "mean_money_usd")),
        noise=noise_reading(entries, noise)).strip()))
    return out


def _thresholds(summary: Mapping[str, Any], net) -> tuple[float, float]:
    """The period's speed-ratio thresholds as the network records them, else the defaults."""
    periods = (net.metadata or {}).get("traffic_data_by_period") or {}
    found = (periods.get(summary.get("period")) or {}).get("thresholds") or {}
    low, average = number(found.get("low_at_least")), number(found.get("average_at_least"))
    if math.isfinite(low) and math.isfinite(average):
        return low, average
    return DEFAULT_THRESHOLDS


def _fleet_text(summary: Mapping[str, Any]) -> str:
    return ", ".join(f"{f['vehicle']} {100 * number(f.get('share')):g}%"
                     + (f" at SOC {soc_pct(f['soc'])}" if f.get("soc") is not None else "")
                     for f in summary.get("fleet") or ()) or DASH


def _limits_blocks(summary: Mapping[str, Any], net) -> list[Block]:
    scenario = summary.get("scenario") or {}
    low_at, average_at = _thresholds(summary, net)
    source = str(summary.get("fleet_source") or "")
    fleet_how = (prose.FLEET_ASSUMED if not source or source.startswith("default")
                 else prose.FLEET_FILE.format(source=source))
    options = " ".join(str(x) for x in scenario.get("sumo_options") or ()) or DASH
    items = [t.format(scenario=scenario.get("name") or DASH, sumo_options=options,
                      low_at=f"{low_at:g}", average_at=f"{average_at:g}", fleet_how=fleet_how,
                      fleet=_fleet_text(summary)) for t in prose.LIMITS]
    return [Heading(2, prose.LIMITS_HEADING), Bullets(tuple(items))]


def _provenance_blocks(summary: Mapping[str, Any], net, name: str) -> list[Block]:
    network, scenario = summary.get("network") or {}, summary.get("scenario") or {}
    items = [f"Network: {name}"]
    if network.get("source"):
        items.append(f"Network source: {network['source']}")
    if network.get("sha256"):
        items.append(f"Network file sha256: {network['sha256']}")
    items.append(f"Network size: {net.n_nodes} nodes, {net.n_segments} directed segments")
    attribution = (net.metadata or {}).get("attribution")
    if attribution:
        items.append(f"Attribution: {attribution}")
    items += [f"Scenario: {scenario.get('name') or DASH}, {_count(scenario.get('trips'))} trips, "
              f"{scenario.get('begin') or DASH} to {scenario.get('end') or DASH}",
              f"SUMO {scenario.get('sumo_version') or DASH}, options: "
              + (" ".join(str(x) for x in scenario.get("sumo_options") or ()) or DASH),
              f"Traffic period: {summary.get('period') or DASH}; seed {summary.get('seed', DASH)}",
              f"Fleet: {summary.get('fleet_source') or DASH}"]
    rows = [[str(f["vehicle"]), pct(100 * number(f.get("share"))),
             soc_pct(f.get("soc")) if f.get("soc") is not None else DASH]
            for f in summary.get("fleet") or ()]
    out: list[Block] = [Heading(2, prose.PROVENANCE_HEADING), Bullets(tuple(items))]
    if rows:
        out.append(table(prose.FLEET_COLUMNS, rows))
    return out


# --- the files


def write_report(out_dir: Path, summary: dict, network) -> list[Path]:
    """Write the adoption report beside ``summary.json``: its figures, ``report.md`` and
    ``report.html``, each whole or not at all.

    Parameters
    ----------
    out_dir : Path
        The study's folder (created if needed).
    summary : dict
        The study's summary (``summary.json``'s content).
    network : Network
        The network it was computed on.

    Returns
    -------
    list of Path
        ``report.html``, ``report.md``, then the figures in report order.

    Raises
    ------
    VpcroError
        When ``summary`` is not an adoption study's summary of this version, or is of another
        network; nothing is written then.
    """
    check_summary(summary)
    _check_network(summary, network)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = write_adoption_figures(summary, network, out_dir)
    blocks = build_adoption_document(summary, network)
    html_path, md_path = out_dir / "report.html", out_dir / "report.md"
    atomic_write_text(md_path, [markdown(blocks, figures)])
    atomic_write_text(html_path, [html_page(blocks, figures)])
    return [html_path, md_path, *figures.values()]
