"""The report as a list of blocks, built from a study's result: what it says, in which order.

It reads the study's typed figures (``StudyResult.summary``, ``.samples``, ``.reach``) and
formats them (``numbers``) into the words of ``prose``. It computes no figure of its own: the
road shares and usable energies it shows are the network's and the vehicles' own
(``Network.summary``, ``Vehicle.usable_energy_kwh``).
"""

from __future__ import annotations

import itertools
import math

from ...core.traffic import CLASSES, DRIVE_CYCLES, SPEED_MPH
from ...core.vehicles import BATTERY_ELECTRIC, PLUG_IN_HYBRID, Vehicle
from ...core.vocabulary import STRATEGY_LABELS
from ..cases import STRATEGIES, TOLERANCE, Case, reference_cases
from ..results import Sample, StudyResult
from ..summary import CaseSummary, PaperNumbers, Summary
from . import prose
from .adoption_cells import beside_paper_blocks
from .blocks import Block, Bullets, Figure, Heading, Missing, Note, Paragraph, table
from .figures import LEVEL_FIGURE, MAP_SAMPLES, tolls_curves
from .numbers import (
    factors,
    fixed,
    minutes,
    number,
    paper_pct,
    pct,
    soc_pct,
    spread,
    usd,
)

__all__ = ["build_document"]


def _state(vehicle: Vehicle, soc: float) -> str:
    """A vehicle state as a column or cell: ``"PHEV20 @ 90%"``, or the name without a battery."""
    return vehicle.name + (f" @ {soc:.0%}" if vehicle.uses_battery else "")


def _soc_vehicle(result: StudyResult) -> tuple[str, float, float] | None:
    """The SOC sample's vehicle and its highest and lowest SOC (the study's first SOC vehicle)."""
    for name in result.summary.soc_study:
        socs = [c.soc for c in result.cases if c.vehicle.name == name]
        if len(socs) > 1:
            return name, max(socs), min(socs)
    return None


def _missing_sample(result: StudyResult, key: str) -> str:
    if key == "cv_hev":
        return prose.MISSING_CV_HEV
    found = _soc_vehicle(result)
    if found is None:
        return prose.MISSING_SOC_VEHICLE
    name, hi, lo = found
    return prose.MISSING_SOC_TRIP.format(name=name, hi=hi, lo=lo)


def _captions(result: StudyResult) -> dict[str, str]:
    found = _soc_vehicle(result)
    soc_routes = (prose.SOC_ROUTES_UNKNOWN if found is None
                  else prose.SOC_ROUTES.format(name=found[0], hi=found[1], lo=found[2]))
    traffic = prose.traffic_word(result.summary.network.traffic)
    out = {name: text.format(traffic=traffic, soc_routes=soc_routes)
           for name, text in prose.CAPTIONS.items()}
    if tolls_curves(result):
        t = result.tolls.summary
        out[LEVEL_FIGURE] += prose.CAPTION_TOLLS.format(
            other=prose.toll_label(result.tolls.rate),
            scope=_scope(t, None))
    return out


def build_document(result: StudyResult) -> list[Block]:
    """The report, block by block.

    Parameters
    ----------
    result : StudyResult
        The study.

    Returns
    -------
    list of Block
        A title, then the headline numbers beside the paper's, figures with their captions,
        results per case, the sample trips, the state-of-charge study, the paper's numbers
        beside the measured ones in full; then the provenance: the network, vehicles and
        prices, definitions.
    """
    s = result.summary
    info = s.network
    name = str(info.name or prose.UNNAMED_NETWORK)
    out: list[Block] = [Heading(1, prose.TITLE.format(name=name)), Paragraph(prose.INTRO)]
    # What was found first; where it comes from (network, vehicles, definitions) last.
    out += _glance_blocks(result)
    captions = _captions(result)
    out += _result_blocks(result, captions)
    out += [Heading(2, prose.SAMPLES_HEADING)]
    for fig_name, key in MAP_SAMPLES.items():
        out.append(Heading(3, prose.SAMPLE_HEADINGS[key]))
        sample = result.samples.get(key)
        if sample is None or not sample.routes:
            out.append(Missing(_missing_sample(result, key)))
            continue
        named = str(sample.origin) in sample.title and str(sample.destination) in sample.title
        out.append(Paragraph(f"{sample.title}." if named else prose.SAMPLE_ENDS.format(
            title=sample.title, origin=sample.origin, destination=sample.destination)))
        out.append(Figure(fig_name, captions[fig_name]))
        out += _sample_blocks(sample)
    out += _soc_blocks(result)
    out += _paper_blocks(result)
    out += _network_blocks(result, name)
    out += _vehicle_blocks(result)
    if s.definitions:
        out += [Heading(2, prose.DEFINITIONS_HEADING),
                Bullets(tuple(f"{k}: {v}" for k, v in s.definitions.items()))]
    return out


def _glance_blocks(result: StudyResult) -> list[Block]:
    """The headline numbers of this study beside the paper's (shares of changed pairs against
    each baseline, and the SOC vehicle's), its scope, and whether its traffic was measured."""
    s = result.summary
    paper, info = s.paper, s.network
    groups = _paper_groups(result)
    rows = []
    for other, template in (("distance", prose.PAPER_ROW_DISTANCE), ("time", None)):
        for group, who in prose.PAPER_WHO.items():
            what = (template.format(who=who, what=prose.PAPER_VS_DISTANCE[0][1]) if template
                    else prose.PAPER_ROW_TIME.format(who=who))
            rows.append([what, paper_pct(_paper_changed(paper, group, other)),
                         measured(s, groups[group], other, "changed_pct")])
    soc = s.soc_study.get(paper.SOC_VEHICLE)
    reference = soc_pct(soc.reference_soc if soc is not None else paper.SOC_REFERENCE)
    for lower, value in paper.soc_changed_pct.items():
        rows.append([prose.PAPER_ROW_SOC.format(vehicle=paper.SOC_VEHICLE, reference=reference,
                                                soc=soc_pct(lower)),
                     paper_pct(value), pct(_soc_changed(s, lower))])
    scope = prose.SCOPE_SAMPLED if s.sampled else prose.SCOPE_ALL
    out: list[Block] = [Heading(2, prose.GLANCE_HEADING),
                        table(prose.GLANCE_COLUMNS, rows), Paragraph(prose.GLANCE_KEY),
                        Paragraph(scope.format(pairs=s.pairs, origins=s.origins, seed=s.seed))]
    kind = prose.traffic_kind(info.traffic)
    if kind:
        out.append(Note(prose.NOT_MEASURED.format(kind=kind,
                                                  traffic=prose.traffic_word(info.traffic))))
    return out


def _network_blocks(result: StudyResult, name: str) -> list[Block]:
    s, info = result.summary, result.summary.network
    items = [f"Name: {name}"]
    if info.description:
        items.append(f"Description: {info.description}")
    if info.source:
        items.append(f"Source: {info.source}")
    if info.file:
        items.append(f"Network file: {info.file}")
    items.append(prose.SIZE.format(nodes=info.nodes, segments=info.segments,
                                   road_mi=fixed(info.road_mi, 2)))
    if info.licence:
        items.append(f"Licence: {info.licence}")
    if info.attribution:
        items.append(f"Attribution: {info.attribution}")
    items.append(f"Traffic: {info.traffic}" if info.traffic else prose.TRAFFIC_UNRECORDED)
    if isinstance(info.period, dict):
        items.append(prose.TRAFFIC_PERIOD.format(
            name=info.period.get("name"), begin=info.period.get("begin"),
            end=info.period.get("end"),
            description=f": {info.period['description']}" if info.period.get("description")
            else ""))
    shares = result.net.summary()["traffic_share_by_distance"]
    items.append(prose.ROAD_BY_CLASS.format(
        shares=", ".join(f"{100 * shares[c]:.0f}% {c}" for c in CLASSES)))
    scope = prose.SCOPE_SAMPLED if s.sampled else prose.SCOPE_ALL
    items.append(scope.format(pairs=s.pairs, origins=s.origins, seed=s.seed))
    return [Heading(2, prose.NETWORK_HEADING), Bullets(tuple(items))]


def _vehicle_blocks(result: StudyResult) -> list[Block]:
    prices = result.summary.prices
    cycles = ", ".join(prose.CYCLE.format(cls=c, cycle=DRIVE_CYCLES[i], mph=SPEED_MPH[i])
                       for i, c in enumerate(CLASSES))
    rows = []
    for c in result.cases:
        v = c.vehicle
        rows.append([c.label, v.kind, fixed(v.battery_kwh, 1) if v.battery_kwh else "—",
                     soc_pct(c.soc) if v.uses_battery else "—",
                     fixed(v.usable_energy_kwh(c.soc), 2) if v.uses_battery else "—",
                     factors(v.mi_per_gal), factors(v.mi_per_kwh)])
    return [Heading(2, prose.VEHICLES_HEADING),
            Paragraph(prose.PRICES.format(electricity=number(prices.electricity_usd_per_kwh),
                                          gasoline=number(prices.gasoline_usd_per_gal),
                                          cycles=cycles)),
            *([Paragraph(prose.TOLLS.format(rate=prices.toll_rate_usd_per_mi))]
              if prices.toll_rate_usd_per_mi else []),
            table(["case", "powertrain", "battery (kWh)", "initial SOC", "usable energy (kWh)",
                   "mi/gal (low / avg / heavy)", "mi/kWh (low / avg / heavy)"], rows)]


def _result_blocks(result: StudyResult, captions: dict[str, str]) -> list[Block]:
    out: list[Block] = [Heading(2, prose.CHANGED_HEADING)]
    out += [Figure(n, captions[n])
            for n in ("changed_routes", "savings_vs_distance", "savings_vs_time")]
    rows = []
    for c in result.cases:
        m = result.summary.for_case(c)
        d, t = m.vs_shortest_distance, m.vs_shortest_time
        rows.append([c.label, pct(d.changed_pct), pct(d.avg_saving_pct), pct(d.max_saving_pct),
                     pct(t.changed_pct), pct(t.avg_saving_pct), pct(t.max_saving_pct)])
    out += [Heading(3, prose.PER_CASE_HEADING),
            table(["case", "changed vs SD", "avg saving vs SD", "max saving vs SD",
                   "changed vs ST", "avg saving vs ST", "max saving vs ST"], rows),
            Paragraph(prose.PER_CASE_KEY)]
    rows = []
    infeasible = []
    unknown_feasibility = False
    for c in result.cases:
        m = result.summary.for_case(c)
        rows.append([c.label, *(fixed(m.mean_distance_mi[st], 2) for st in STRATEGIES),
                     *(minutes(m.mean_time_h[st]) for st in STRATEGIES),
                     *(usd(m.mean_cost_usd[st]) for st in STRATEGIES)])
        for st in STRATEGIES:
            v = number(m.infeasible_pct[st])
            if not math.isfinite(v):
                unknown_feasibility = True
            elif v > 0:
                infeasible.append(prose.INFEASIBLE_CASE.format(
                    label=c.label, strategy=STRATEGY_LABELS[st], pct=v))
    out += [table(["case", "mi SD", "mi ST", "mi LC", "min SD", "min ST", "min LC", "cost SD",
                   "cost ST", "cost LC"], rows),
            Paragraph(prose.MEANS_KEY)]
    if infeasible:
        out.append(Paragraph(prose.INFEASIBLE.format(cases="; ".join(infeasible))))
    elif not unknown_feasibility:
        out.append(Paragraph(prose.ALL_FEASIBLE))
    out += _time_blocks(result, captions)
    out += _toll_blocks(result)
    out += [Heading(2, prose.TRAFFIC_HEADING),
            Figure("traffic_composition", captions["traffic_composition"]),
            Figure("travel_time", captions["travel_time"])]
    return out


def _time_blocks(result: StudyResult, captions: dict[str, str]) -> list[Block]:
    """What a saving costs in minutes, and the shares changed as the value of time rises."""
    from ..timevalue import SEARCH_EVERY

    s = result.summary
    rows = []
    for c in result.cases:
        m = s.for_case(c).minutes_per_usd_saved
        if not m:
            continue
        rows.append([c.label, str(m["pairs"]),
                     *(fixed(m[k], 1) if m[k] is not None else "-"
                       for k in ("p25", "median", "p75"))])
    out: list[Block] = [Heading(2, prose.TIME_HEADING), Paragraph(prose.TIME_COST)]
    if rows:
        out.append(table(list(prose.TIME_COST_COLUMNS), rows))
    levels = list(s.values_of_time)
    if not levels:
        return out + [Missing(prose.LEVELS_NONE)]
    refs = [result.cases[i] for i in reference_cases(result.cases).values()]
    first = s.for_case(refs[0]).value_of_time if refs else {}
    reading = ""
    if first and len(levels) > 1:
        at0 = first[f"{levels[0]:g}"]["changed_pct"]
        atmax = first[f"{levels[-1]:g}"]["changed_pct"]
        reading = prose.LEVELS_READING.format(
            vehicle=refs[0].label, at0=at0, atmax=atmax, vmax=levels[-1],
            meaning=prose.LEVELS_MOST if atmax < at0 / 2 else prose.LEVELS_MANY)
    out += [Paragraph(prose.LEVELS.format(reading=reading)),
            Figure(LEVEL_FIGURE, captions[LEVEL_FIGURE])]
    rows = []
    exact = True
    for c in result.cases:
        shares = s.for_case(c).value_of_time
        cells = []
        for v in levels:
            x = shares[f"{v:g}"]
            if x["exact"]:
                cells.append(pct(x["changed_pct"]))
            else:
                exact = False
                cells.append(f"~{pct(x['changed_pct'])} [{pct(x['low_pct'])}-"
                             f"{pct(x['high_pct'])}]")
        rows.append([c.label, *cells])
    out.append(table(["case", *(f"${v:g}/h" for v in levels)], rows))
    out.append(Paragraph(prose.LEVELS_METHOD.format(every=SEARCH_EVERY) if not exact
                         else prose.LEVELS_EXACT))
    if not exact:
        out.append(Paragraph(prose.LEVELS_COLUMNS_KEY))
    return out


def _toll_blocks(result: StudyResult) -> list[Block]:
    """The study beside the same study at another toll rate (``StudyResult.tolls``): each
    case's changed shares and savings at both, what the tolls do to the CV's and an
    electrified vehicle's, and whether the paper's findings hold at both."""
    t = result.tolls
    if t is None:
        return []
    s, x = result.summary, t.summary
    main, other = prose.toll_label(s.prices.toll_rate_usd_per_mi), prose.toll_label(t.rate)
    out: list[Block] = [Heading(2, prose.TOLLS_HEADING), Paragraph(prose.TOLLS_INTRO.format(
        other=other, main=main, segments=t.tolled_segments, all_segments=s.network.segments,
        rate=t.rate, source=t.source or prose.TOLLS_SOURCE_UNKNOWN,
        main_scope=_scope(s, None), other_scope=_scope(x, None)))]
    rows = []
    for c in result.cases:
        m, y = s.for_case(c), _case_summary(x, c)
        if y is None:
            continue
        rows.append([c.label, *(pct(getattr(z.vs(other_route), key))
                                for other_route in ("distance", "time")
                                for key in ("changed_pct", "avg_saving_pct")
                                for z in (m, y))])
    out += [table([h.format(main=main, other=other) for h in prose.TOLLS_COLUMNS], rows),
            Paragraph(prose.TOLLS_KEY)]
    groups = _paper_groups(result)
    ev = next((c for c in groups["electrified"] if c.vehicle.kind == BATTERY_ELECTRIC),
              groups["electrified"][0] if groups["electrified"] else None)
    readers = [c for c in (*groups["CV"][:1], ev) if c is not None
               and _case_summary(x, c) is not None]
    if readers:
        out.append(Paragraph(" ".join(prose.TOLLS_READING.format(
            other=other, main=main, vehicle=c.label,
            st_other=pct(_changed(x, c, "time")), st_main=pct(_changed(s, c, "time")),
            save_other=pct(_changed(x, c, "time", "avg_saving_pct")),
            save_main=pct(_changed(s, c, "time", "avg_saving_pct")),
            sd_other=pct(_changed(x, c, "distance")), sd_main=pct(_changed(s, c, "distance")))
            for c in readers)))
    items, varying, checked = _findings(result, groups, [(main, s), (other, x)])
    out += [Paragraph(prose.TOLLS_FINDINGS), Bullets(tuple(items))]
    if varying:
        out.append(Paragraph(prose.TOLLS_TURN.format(names=_names(varying))))
    elif checked:
        out.append(Paragraph(prose.TOLLS_SAME))
    levels = [v for v in s.values_of_time if v in x.values_of_time]
    if readers and len(levels) > 1:
        c, key = readers[0], f"{levels[-1]:g}"
        out.append(Paragraph(prose.TOLLS_LEVELS.format(
            other=other, main=main, vmax=levels[-1], vehicle=c.label,
            other_pct=pct(_case_summary(x, c).value_of_time[key]["changed_pct"]),
            main_pct=pct(s.for_case(c).value_of_time[key]["changed_pct"]))))
    if (x.origins, x.sampled, x.seed) != (s.origins, s.sampled, s.seed):
        out.append(Paragraph(prose.TOLLS_SAMPLED.format(other=other)))
    return out


def _sample_blocks(sample: Sample) -> list[Block]:
    """The sample's routes, and each route's cost for each vehicle state among the sample's."""
    rows = []
    for label, r in sample.routes.items():
        rows.append([label, _state(r.vehicle, r.soc), f"{r.distance_mi:.2f}",
                     f"{60 * r.time_h:.1f}", f"${r.cost_usd:.4f}", f"{r.electricity_kwh:.3f}",
                     f"{r.gasoline_gal:.4f}",
                     " / ".join(f"{r.distance_by_traffic_mi.get(c, 0.0):.2f}" for c in CLASSES),
                     str(len(r.segments))])
    out: list[Block] = [table(["route", "priced for", "mi", "min", "cost", "kWh", "gal",
                               "low / avg / heavy mi", "segments"], rows)]
    if sample.repriced:
        out += [Paragraph(prose.REPRICED), table(
            ["route", *(_state(c.vehicle, c.soc) for c in sample.states)],
            ([label, *(f"${p.cost_usd:.4f}" + ("" if p.feasible else " (infeasible)")
                       for p in priced)]
             for label, priced in sample.repriced.items()))]
    return out


def _soc_blocks(result: StudyResult) -> list[Block]:
    paper = result.summary.paper
    rows = []
    for vehicle, study in result.summary.soc_study.items():
        ref = study.reference_soc
        for soc, value in study.changed_pct.items():
            rows.append([vehicle, soc_pct(ref), soc_pct(soc), pct(value),
                         paper_pct(paper.soc_changed_pct_for(vehicle, ref, soc))])
    out: list[Block] = [Heading(2, prose.SOC_HEADING), Paragraph(prose.SOC_STUDY)]
    if not rows:
        plug_in = any(c.vehicle.kind == PLUG_IN_HYBRID for c in result.cases)
        return out + [Missing(prose.NO_SOC_STUDY if plug_in else prose.NO_PLUG_IN_HYBRID)]
    out.append(table(["vehicle", "reference SOC", "SOC", "pairs changed", "paper"], rows))
    for reach in result.reach:
        lo, hi = reach.electric_mi
        text = prose.REACH.format(soc=reach.case.soc, vehicle=reach.case.vehicle.name,
                                  usable=reach.usable_kwh, lo=lo, hi=hi)
        if reach.mean_trip_mi is not None:
            text += prose.REACH_TRIPS.format(mean=reach.mean_trip_mi,
                                             longest=reach.longest_trip_mi)
        if reach.gasoline_pct is not None:
            text += prose.REACH_GASOLINE.format(pct=reach.gasoline_pct)
        out.append(Paragraph(text + "."))
    return out


def _paper_groups(result: StudyResult) -> dict[str, list[Case]]:
    """The paper's groups ("CV", "electrified") of the study's reference cases (each vehicle at
    its highest SOC), in the cases' order."""
    paper = result.summary.paper
    refs = set(reference_cases(result.cases).values())
    groups: dict[str, list[Case]] = {"CV": [], "electrified": []}
    for i, c in enumerate(result.cases):
        if i in refs:
            groups[paper.group(c.vehicle)].append(c)
    return groups


def _case_summary(summary: Summary, case: Case) -> CaseSummary | None:
    """The figures of ``case`` in ``summary``, or None when that study has no such case (a
    compared period's study need not have them all)."""
    return summary.vehicles.get(case.vehicle.name, {}).get(case.soc)


def _changed(summary: Summary, case: Case, other: str, key: str = "changed_pct") -> float | None:
    m = _case_summary(summary, case)
    return None if m is None else getattr(m.vs(other), key)


def measured(summary: Summary, cases: list[Case], other: str, key: str) -> str:
    """One group's measured value in one study: ``key`` of the comparison with ``other``'s
    route, over ``cases`` (``numbers.spread``)."""
    return spread([(c.label, _changed(summary, c, other, key)) for c in cases])


def _soc_changed(summary: Summary, lower: float) -> float | None:
    """The paper's SOC vehicle's share of changed routes at ``lower`` in ``summary``."""
    soc = summary.soc_study.get(summary.paper.SOC_VEHICLE)
    return soc.changed_pct_at(lower) if soc is not None else None


def _period_name(summary: Summary, fallback: str | None = None) -> str | None:
    """A study's traffic period as a column header reads it: ``"off-peak 09:45-10:30"``; its
    name in ``periods`` (``fallback``) when its network does not say; None when neither."""
    period = summary.network.period
    if isinstance(period, dict) and period.get("name"):
        if period.get("begin") and period.get("end"):
            return prose.PERIOD_SPAN.format(name=period["name"], begin=period["begin"],
                                            end=period["end"])
        return str(period["name"])
    return fallback


def _column(summary: Summary, period: str | None) -> str:
    """A measured column's header: the study's period and its origins."""
    scope = (prose.COLUMN_SAMPLED.format(origins=summary.origins, seed=summary.seed)
             if summary.sampled else prose.COLUMN_ALL_PAIRS)
    if period is None:
        return prose.MEASURED_COLUMN_HERE.format(scope=scope)
    return prose.MEASURED_COLUMN.format(period=period, scope=scope)


def _scope(summary: Summary, period: str | None) -> str:
    """A study's pairs and origins, after its period when it has one."""
    text = prose.PAIRS_SAMPLED if summary.sampled else prose.PAIRS_ALL
    pairs = text.format(pairs=summary.pairs, origins=summary.origins, seed=summary.seed)
    return pairs if period is None else prose.PERIOD_PAIRS.format(period=period, pairs=pairs)


def _paper_blocks(result: StudyResult) -> list[Block]:
    s = result.summary
    paper, info = s.paper, s.network
    groups = _paper_groups(result)
    # The main study first, then each other period's: (header's period, summary).
    studies: list[tuple[str | None, Summary]] = [(_period_name(s), s)]
    studies += [(_period_name(other, name), other) for name, other in result.periods.items()]

    rows = []
    for group, who in prose.PAPER_WHO.items():
        for key, what in prose.PAPER_VS_DISTANCE:
            rows.append([prose.PAPER_ROW_DISTANCE.format(who=who, what=what),
                         paper_pct(getattr(paper.vs_shortest_distance[group], key)),
                         *(measured(x, groups[group], "distance", key) for _, x in studies)])
    for group, who in prose.PAPER_WHO.items():
        rows.append([prose.PAPER_ROW_TIME.format(who=who),
                     paper_pct(paper.vs_shortest_time_changed_pct[group]),
                     *(measured(x, groups[group], "time", "changed_pct") for _, x in studies)])
    soc = s.soc_study.get(paper.SOC_VEHICLE)
    reference = soc_pct(soc.reference_soc if soc is not None else paper.SOC_REFERENCE)
    for lower, value in paper.soc_changed_pct.items():
        rows.append([prose.PAPER_ROW_SOC.format(vehicle=paper.SOC_VEHICLE, reference=reference,
                                                soc=soc_pct(lower)),
                     paper_pct(value), *(pct(_soc_changed(x, lower)) for _, x in studies)])
    kind = prose.traffic_kind(info.traffic)
    traffic_here = (prose.TRAFFIC_HERE_KNOWN.format(kind=kind) if kind else
                    prose.TRAFFIC_HERE_SOURCE.format(
                        source=info.traffic or prose.TRAFFIC_UNKNOWN_SOURCE))
    if result.periods:
        headers = [_column(x, period) for period, x in studies]
    else:
        headers = [prose.MEASURED_HERE]
    out: list[Block] = [
        Heading(2, prose.PAPER_HEADING),
        table(["quantity", "paper (Shanghai)", *headers], rows)]
    if result.periods:
        out.append(Paragraph(prose.PERIODS_NOTE.format(
            kind=prose.PERIODS_KIND.format(kind=kind) if kind else "",
            others="; ".join(_scope(x, period) for period, x in studies[1:]),
            main=_scope(s, studies[0][0]))))
    out.append(Paragraph(prose.PAPER_GROUPS.format(
        cases=", ".join(c.label for c in groups["electrified"]) or prose.NO_CASES)))
    periods_why = ""
    if result.periods:
        out += _findings_blocks(result, groups, studies)
        periods_why = prose.PERIODS_WHY.format(
            traffic=prose.traffic_word(info.traffic),
            sampled=prose.PERIODS_SAMPLED if any(x.sampled for x in result.periods.values())
            else "")
    out.append(Paragraph(prose.WHY_DIFFER.format(
        nodes=info.nodes, segments=info.segments,
        sampled=prose.SAMPLED_ORIGINS if s.sampled else "", traffic=traffic_here,
        periods=periods_why)))
    return out + _adoption_blocks(result)


def _adoption_blocks(result: StudyResult) -> list[Block]:
    """Many drivers at once: the adoption study's levels when the study was given one, else
    how to make one."""
    out: list[Block] = [Heading(3, prose.ADOPTION_HEADING)]
    if result.adoption is None:
        return out + [Paragraph(prose.ADOPTION_HOW)]
    return out + beside_paper_blocks(result.adoption)


def _shown(x: float | None) -> float | None:
    """A percentage as the report shows it (``numbers.pct``: one decimal), so that a finding's
    words agree with its numbers."""
    v = number(x)
    return round(v, 1) if math.isfinite(v) else None


def _paper_changed(paper: PaperNumbers, group: str, other: str) -> float:
    """The paper's share of changed pairs for ``group`` against ``other``'s route."""
    if other == "distance":
        return paper.vs_shortest_distance[group].changed_pct
    return paper.vs_shortest_time_changed_pct[group]


def _findings_blocks(result: StudyResult, groups: dict[str, list[Case]],
                     studies: list[tuple[str | None, Summary]]) -> list[Block]:
    """The paper's directional findings, checked on each study's numbers (``_findings``)."""
    items, varying, checked = _findings(result, groups, studies)
    out: list[Block] = [Heading(3, prose.DIFFER_HEADING), Paragraph(prose.FINDINGS_INTRO),
                        Bullets(tuple(items))]
    if varying:
        out.append(Paragraph(prose.FINDINGS_VARY.format(names=_names(varying))))
    elif checked:
        out.append(Paragraph(prose.FINDINGS_SAME))
    return out


def _names(varying: list[str]) -> str:
    """Findings' names as one phrase: "a, b and c"."""
    return prose.FINDING_NAMES_JOIN.join(
        [prose.FINDING_NAMES_COMMA.join(varying[:-1]), varying[-1]] if len(varying) > 1
        else varying)


def _findings(result: StudyResult, groups: dict[str, list[Case]],
              studies: list[tuple[str | None, Summary]]) -> tuple[list[str], list[str], bool]:
    """The paper's directional findings, checked on each study's numbers: whether the CV
    changes more routes than an electrified vehicle against the shortest-distance route and
    fewer against the shortest-time route, and whether the paper's SOC vehicle changes more
    routes as its SOC falls.

    Returns
    -------
    tuple
        One line per study; the names of the findings whose verdict differs between studies;
        whether any finding could be checked.
    """
    paper = result.summary.paper
    cv = groups["CV"][0] if groups["CV"] else None
    # The paper's electrified group, as one vehicle: the first battery electric case, else the
    # first electrified one.
    ev = next((c for c in groups["electrified"] if c.vehicle.kind == BATTERY_ELECTRIC),
              groups["electrified"][0] if groups["electrified"] else None)
    cv_label = cv.label if cv else prose.FINDING_NO_CV
    ev_label = ev.label if ev else prose.FINDING_NO_EV
    lowers = sorted(paper.soc_changed_pct, reverse=True)
    socs = prose.SOC_ARROW.join(soc_pct(x) for x in (paper.SOC_REFERENCE, *lowers))
    verdicts: dict[str, set[bool]] = {"distance": set(), "time": set(), "soc": set()}
    items = []
    for period, x in studies:
        found = []
        for other, template, more in (("distance", prose.FINDING_DISTANCE, True),
                                      ("time", prose.FINDING_TIME, False)):
            a = _shown(_changed(x, cv, other)) if cv else None
            b = _shown(_changed(x, ev, other)) if ev else None
            holds = None if a is None or b is None else (a > b if more else a < b)
            if holds is not None:
                verdicts[other].add(holds)
            found.append(template.format(
                cv=cv_label, ev=ev_label,
                cv_pct=pct(a), ev_pct=pct(b), verdict=prose.VERDICTS[holds],
                paper_cv=paper_pct(_paper_changed(paper, "CV", other)),
                paper_ev=paper_pct(_paper_changed(paper, "electrified", other))))
        values = [_shown(_soc_changed(x, lower)) for lower in lowers]
        soc_study = x.soc_study.get(paper.SOC_VEHICLE)
        holds = None
        if (soc_study is not None
                and abs(soc_study.reference_soc - paper.SOC_REFERENCE) < TOLERANCE
                and all(v is not None for v in values)):
            # From the reference, where no route has changed, each lower SOC changes more.
            seq = [0.0, *values]
            holds = all(b > a for a, b in itertools.pairwise(seq))
            verdicts["soc"].add(holds)
        found.append(prose.FINDING_SOC.format(
            vehicle=paper.SOC_VEHICLE, socs=socs, verdict=prose.VERDICTS[holds],
            values=prose.SOC_AND.join(prose.FINDING_SOC_VALUE.format(pct=pct(v), soc=soc_pct(lo))
                                      for v, lo in zip(values, lowers)),
            paper=prose.SOC_AND.join(paper_pct(paper.soc_changed_pct[lo]) for lo in lowers)))
        items.append(prose.FINDINGS_PERIOD.format(
            period=period or prose.MAIN_UNNAMED,
            findings=prose.FINDING_SEPARATOR.join(found)))
    varying = [prose.FINDING_NAMES[k].format(cv=cv_label, ev=ev_label, vehicle=paper.SOC_VEHICLE)
               for k, v in verdicts.items() if len(v) > 1]
    return items, varying, any(verdicts.values())
