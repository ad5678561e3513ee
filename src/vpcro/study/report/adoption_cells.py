"""The adoption report's cells and its reading against the noise floor: what its document and
the study report's section beside the paper (``beside_paper_blocks``) both show, from an adoption
study's summary alone."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from . import adoption_prose as prose
from .adoption_figures import adopter_count, group_value
from .blocks import Block, Paragraph, table
from .numbers import DASH, fixed, number, pct


def level(x: Any) -> str:
    """A level as a cell: ``10%``."""
    return f"{number(x):g}%"


def signed_pct(new: float, old: float) -> str:
    """The change from ``old`` to ``new`` in percent, signed, to a tenth."""
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return DASH
    return f"{100.0 * (new - old) / old:+.1f}%"


def cell(group: Mapping[str, Any] | None, key: str, show) -> str:
    """A group's figure as a cell; a group without trips says so instead of a dash."""
    if not group or not number(group.get("trips")) > 0:
        return prose.NO_TRIPS
    return show(group.get(key))


def count(x: Any) -> str:
    """A count as a cell."""
    v = number(x)
    return f"{v:.0f}" if math.isfinite(v) else DASH


def minutes(x: Any) -> str:
    """Mean minutes per trip to a hundredth: levels differ by seconds."""
    return fixed(x, 2)


def residual(x: Any) -> str:
    """A share (0-1) as a percentage to a hundredth: the tolerance is a percent or so."""
    v = number(x)
    return f"{100.0 * v:.2f}%" if math.isfinite(v) else DASH


def savings(entry: Mapping[str, Any]) -> dict[str, Any]:
    """A level's adopter savings with their count of trips (a group, for ``cell``)."""
    return {**(entry.get("adopter_savings") or {}), "trips": adopter_count(entry)}


def changed_km(entry: Mapping[str, Any]) -> float:
    """The km of road of a level's changed segments."""
    return sum(number(c.get("length_m")) for c in entry.get("changed_segments") or ()) / 1000.0


def signed(x: Any, digits: int, unit: str = "") -> str:
    """A signed number with ``digits`` decimals and its unit."""
    v = number(x)
    return f"{v:+.{digits}f}{unit}" if math.isfinite(v) else DASH


def floor_of(summary: Mapping[str, Any]) -> Mapping[str, Any] | None:
    """The summary's noise floor, None when it records none."""
    noise = summary.get("noise_floor")
    return noise if isinstance(noise, Mapping) else None


def change_pct(entry: Mapping[str, Any], base: Mapping[str, Any], key: str) -> float:
    """A level's fleet figure ``key`` against level 0's, in percent (NaN where none)."""
    new, old = group_value(entry["fleet"], key), group_value(base["fleet"], key)
    return 100.0 * (new - old) / old if math.isfinite(new) and old else math.nan


def beyond_noise(entry: Mapping[str, Any], base: Mapping[str, Any],
                  noise: Mapping[str, Any] | None) -> list[str] | None:
    """Which of a level's changes from level 0 (``time``, ``money``, ``classes``) are larger
    than the noise floor's; None without a floor, or for level 0 itself."""
    if noise is None or entry is base:
        return None
    out = []
    for what, key in (("time", "mean_time_min"), ("money", "mean_money_usd")):
        change = group_value(entry["fleet"], key) - group_value(base["fleet"], key)
        floor = number(noise.get(f"{key}_change"))
        if math.isfinite(change) and math.isfinite(floor) and abs(change) > abs(floor):
            out.append(what)
    if len(entry.get("changed_segments") or ()) > number(noise.get("changed_segments")):
        out.append("classes")
    return out


def beyond_cell(beyond: list[str] | None) -> str:
    if beyond is None:
        return DASH
    return ", ".join(prose.NOISE_WHAT[w] for w in beyond) or prose.NONE_BEYOND


def noise_reading(entries: Sequence[Mapping[str, Any]], noise: Mapping[str, Any] | None) -> str:
    """Which levels' changes exceed the noise floor and which do not, in a sentence (empty
    without a floor)."""
    if noise is None or len(entries) < 2:
        return ""
    beyond = [level(e["level"]) for e in entries[1:] if beyond_noise(e, entries[0], noise)]
    within = [level(e["level"]) for e in entries[1:]
              if not beyond_noise(e, entries[0], noise)]
    return prose.PAPER_NOISE.format(
        beyond=prose.PAPER_BEYOND.format(levels=", ".join(beyond)) if beyond
        else prose.PAPER_NO_BEYOND,
        within=prose.PAPER_WITHIN.format(levels=", ".join(within)) if within else "").strip()


def beside_paper_blocks(summary: Mapping[str, Any]) -> list[Block]:
    """The adoption study's levels for the main study report's section beside the paper: a
    paragraph and a table per level (saving, survival, noise floor, convergence).

    Parameters
    ----------
    summary : mapping
        An adoption study's summary (``adoption.check_summary``).
    """
    entries = sorted(summary["per_level"], key=lambda e: number(e["level"]))
    noise = floor_of(summary)
    scenario = summary.get("scenario") or {}
    rows = []
    for e in entries:
        s = savings(e)
        rows.append([level(e["level"]), count(adopter_count(e)), cell(s, "pct", pct),
                     cell(s, "fixed_traffic_pct", pct), cell(s, "survives_pct", pct),
                     cell(e["fleet"], "mean_time_min", minutes),
                     str(len(e.get("changed_segments") or ())),
                     beyond_cell(beyond_noise(e, entries[0], noise)),
                     prose.YES if e.get("converged") else prose.NO])
    text = prose.BESIDE_PAPER.format(
        scenario=scenario.get("name") or DASH, trips=count(scenario.get("trips")),
        seed=summary.get("seed", DASH), noise=noise_reading(entries, noise))
    return [Paragraph(" ".join(text.split())), table(prose.BESIDE_PAPER_COLUMNS, rows)]
