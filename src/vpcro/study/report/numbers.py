"""Numbers as the report writes them; each formatter gives a dash for a missing or non-finite
value, so a table cell is never "nan"."""

from __future__ import annotations

import functools
import math
from typing import Any, Callable, Iterable, Sequence

DASH = "—"


def number(x: Any) -> float:
    """``x`` as a float.

    Parameters
    ----------
    x : Any

    Returns
    -------
    float
        NaN when ``x`` is missing or not a number.
    """
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def _or_dash(show: Callable[..., str]) -> Callable[..., str]:
    # One place for the rule every formatter follows: a dash unless a finite number.
    @functools.wraps(show)
    def shown(x: Any, *args: Any) -> str:
        v = number(x)
        return show(v, *args) if math.isfinite(v) else DASH

    return shown


@_or_dash
def pct(x: float) -> str:
    """A percentage with one decimal: ``12.345`` -> ``"12.3%"``.

    Parameters
    ----------
    x : float or None
        In percent.

    Returns
    -------
    str
    """
    return f"{x:.1f}%"


@_or_dash
def fixed(x: float, digits: int = 2, unit: str = "") -> str:
    """A number with ``digits`` decimals and an optional unit: ``0.614`` -> ``"0.61 mi"``.

    Parameters
    ----------
    x : float or None
    digits : int
        Decimals.
    unit : str
        Written right after the number (with its own leading space, if any).

    Returns
    -------
    str
    """
    return f"{x:.{digits}f}{unit}"


@_or_dash
def minutes(hours: float) -> str:
    """Hours as minutes with one decimal: ``0.04`` -> ``"2.4"``.

    Parameters
    ----------
    hours : float or None

    Returns
    -------
    str
    """
    return f"{60.0 * hours:.1f}"


@_or_dash
def usd(x: float) -> str:
    """US dollars to a hundredth of a cent: ``0.05`` -> ``"$0.0500"``.

    Parameters
    ----------
    x : float or None

    Returns
    -------
    str
    """
    return f"${x:.4f}"


@_or_dash
def soc_pct(soc: float) -> str:
    """A state of charge (0-1) as a whole percentage: ``0.9`` -> ``"90%"``.

    Parameters
    ----------
    soc : float or None

    Returns
    -------
    str
    """
    return f"{soc:.0%}"


@_or_dash
def paper_pct(x: float) -> str:
    """One of the paper's percentages, as short as it was given: ``81.0`` -> ``"81%"``.

    Parameters
    ----------
    x : float or None

    Returns
    -------
    str
    """
    return f"{x:g}%"


def factors(values: Iterable[Any] | None) -> str:
    """Conversion factors per traffic class: ``"52.8 / 32.1 / 16.4"``.

    Parameters
    ----------
    values : iterable or None

    Returns
    -------
    str
    """
    if values is None:
        return DASH
    return " / ".join(f"{float(x):g}" for x in values)


def spread(values: Sequence[tuple[str, Any]]) -> str:
    """Percentages of several cases: the one value, or their range, mean and each one.

    Parameters
    ----------
    values : sequence of (str, float or None)
        Case label and percentage; the missing ones are left out.

    Returns
    -------
    str
        ``"33.3–41.7% (mean 37.5%; HEV 41.7%, BEV100 @ 90% 33.3%)"``.
    """
    known = [(label, number(x)) for label, x in values if math.isfinite(number(x))]
    if not known:
        return DASH
    if len(known) == 1:
        return pct(known[0][1])
    nums = [v for _, v in known]
    return (f"{min(nums):.1f}–{max(nums):.1f}% (mean {sum(nums) / len(nums):.1f}%; "
            + ", ".join(f"{label} {v:.1f}%" for label, v in known) + ")")
