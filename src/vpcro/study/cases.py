"""The study's cases, each vehicle at a state of charge, and where each one's rows are in the
pairs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .._errors import VpcroError
from ..core.vehicles import PLUG_IN_HYBRID, Vehicle, check_soc
from ..core.vocabulary import OBJECTIVES

DEFAULT_VEHICLES = ("CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100")
DEFAULT_SOCS = (0.9, 0.6, 0.4)
#: The vehicles studied at every SOC by default, as in the paper; where none of them is among
#: the study's vehicles, ``default_soc_vehicles`` picks a plug-in hybrid that is.
DEFAULT_SOC_VEHICLES = ("PHEV20",)

#: The strategies every pair is routed by, in the order of the pairs' columns.
STRATEGIES: tuple[str, ...] = OBJECTIVES

#: The strategies the least-cost route is compared with.
BASELINES: tuple[str, ...] = tuple(s for s in STRATEGIES if s != "cost")

#: The study's one tolerance. Two costs within it (relative) are a tie, so a route is changed
#: only when strictly cheaper beyond it (``cost_least < cost_other * (1 - TOLERANCE)``); two
#: states of charge within it (absolute) are the same one (the paper's nominal 0.6 is the
#: study's 0.6).
TOLERANCE = 1e-9
#: ``TOLERANCE`` as the summary and the report write it.
TOLERANCE_TEXT = f"1e{round(math.log10(TOLERANCE))}"


@dataclass(frozen=True)
class Case:
    """One vehicle at one starting state of charge.

    Attributes
    ----------
    vehicle : Vehicle
    soc : float
        The state of charge at the origin (0-1).
    """

    vehicle: Vehicle
    soc: float

    @property
    def label(self) -> str:
        """The case's name in the pairs file and the report: ``"PHEV20 @ 90%"``, or the vehicle's
        name when it has no battery to charge."""
        if not self.vehicle.uses_battery:
            return self.vehicle.name
        # Whole percents as before ("90%"); finer SOCs keep their digits, so labels stay distinct.
        pct = f"{self.soc:.0%}" if round(self.soc, 2) == self.soc else f"{100 * self.soc:.6g}%"
        return f"{self.vehicle.name} @ {pct}"


def default_soc_vehicles(vehicles: Sequence[Vehicle]) -> tuple[str, ...]:
    """The vehicles to study at every SOC when none are named: the paper's.

    Parameters
    ----------
    vehicles : sequence of Vehicle
        The study's vehicles.

    Returns
    -------
    tuple of str
        The names of ``DEFAULT_SOC_VEHICLES`` that are among ``vehicles``; where none is, the
        plug-in hybrid with the smallest battery (the first of equal ones), whose routes depend
        the most on the SOC as the paper's PHEV20's do; and where there is no plug-in hybrid,
        none (no SOC study).
    """
    names = {v.name.lower(): v.name for v in vehicles}
    found = tuple(names[d.lower()] for d in DEFAULT_SOC_VEHICLES if d.lower() in names)
    if found:
        return found
    plug_ins = [v for v in vehicles if v.kind == PLUG_IN_HYBRID]
    # The smallest battery runs out on the shortest trips, so its routes change the most.
    return (min(plug_ins, key=lambda v: v.battery_kwh).name,) if plug_ins else ()


def make_cases(vehicles: Sequence[Vehicle], socs: Sequence[float] = DEFAULT_SOCS,
               soc_vehicles: Iterable[str] | None = None) -> list[Case]:
    """The study's cases: each vehicle at the highest SOC, the SOC vehicles at every SOC.

    Parameters
    ----------
    vehicles : sequence of Vehicle
        The vehicles, each once.
    socs : sequence of float
        States of charge (0-1), none repeated; the highest is every vehicle's.
    soc_vehicles : iterable of str, optional
        Names (any case) of the vehicles to study at every SOC, from highest to lowest; by
        default ``default_soc_vehicles(vehicles)``.

    Returns
    -------
    list of Case
        In ``vehicles``' order.

    Raises
    ------
    VpcroError
        When ``socs`` is empty, repeats a value, holds one outside 0-1 or two too close to tell
        apart in the labels; when ``vehicles`` names a vehicle twice; or when ``soc_vehicles``
        names one that is not among ``vehicles`` or one without a battery (a CV: it has no SOC).
    """
    socs = [check_soc(s, where="--socs") for s in socs]
    if not socs:
        raise VpcroError("--socs needs at least one state of charge")
    if len(set(socs)) != len(socs):
        raise VpcroError(f"--socs has a repeated value: {socs}")
    names = {v.name.lower() for v in vehicles}
    if len(names) != len(vehicles):
        raise VpcroError(f"--vehicles names a vehicle twice: {[v.name for v in vehicles]}")
    if soc_vehicles is None:
        soc_vehicles = default_soc_vehicles(vehicles)
    soc_vehicles = list(soc_vehicles)
    wanted = {s.lower() for s in soc_vehicles}
    missing = [s for s in soc_vehicles if s.lower() not in names]
    if missing:
        raise VpcroError(f"--soc-vehicles names {missing[0]!r}, which is not among the study's "
                         f"vehicles ({', '.join(v.name for v in vehicles)})")
    flat = next((v for v in vehicles if v.name.lower() in wanted and not v.uses_battery), None)
    if flat is not None and len(socs) > 1:
        raise VpcroError(f"--soc-vehicles names {flat.name}, a {flat.kind} vehicle: it runs on "
                         f"no battery, so its routes do not depend on a state of charge; name "
                         f"plug-in vehicles only")
    top = max(socs)
    cases = []
    for v in vehicles:
        for soc in (sorted(socs, reverse=True) if v.name.lower() in wanted else [top]):
            cases.append(Case(v, soc))
    labels = [c.label for c in cases]
    if len(set(labels)) != len(labels):  # the label is a case's name in the pairs file
        raise VpcroError(f"--socs {socs} are too close to tell apart in the case labels")
    return cases


def reference_cases(cases: Sequence[Case]) -> dict[str, int]:
    """Each vehicle's reference case for the SOC study: its highest SOC, wherever it is listed.

    Parameters
    ----------
    cases : sequence of Case

    Returns
    -------
    dict of str to int
        Vehicle name -> index of its case with the highest SOC (the first of equal ones).
    """
    top: dict[str, int] = {}
    for i, case in enumerate(cases):
        j = top.get(case.vehicle.name)
        if j is None or case.soc > cases[j].soc:
            top[case.vehicle.name] = i
    return top


def case_rows(pairs: Mapping[str, np.ndarray],
              cases: Sequence[Case]) -> list[tuple[slice | np.ndarray, int]]:
    """Each case's rows of the pairs (by its label) and their number.

    Parameters
    ----------
    pairs : mapping of str to numpy.ndarray
        The pairs' columns (``StudyResult.pairs``); only ``"case"`` is read.
    cases : sequence of Case

    Returns
    -------
    list of (slice or numpy.ndarray, int)
        Per case, its rows as a slice (a view, no copies) when they are one run, as
        ``run_study`` writes them, else as their indices in order; and how many there are.
    """
    labels = np.asarray(pairs["case"])
    starts = (np.flatnonzero(np.concatenate(([True], labels[1:] != labels[:-1])))
              if len(labels) else np.zeros(0, dtype=np.int64))
    ends = np.append(starts[1:], len(labels))
    runs: dict[Any, list[tuple[int, int]]] = {}
    for s, e in zip(starts.tolist(), ends.tolist()):
        runs.setdefault(labels[s], []).append((s, e))
    out: list[tuple[slice | np.ndarray, int]] = []
    for case in cases:
        mine = runs.get(case.label, [])
        if len(mine) == 1:
            out.append((slice(*mine[0]), mine[0][1] - mine[0][0]))
        else:
            idx = np.concatenate([np.arange(s, e) for s, e in mine] or [np.zeros(0, int)])
            out.append((idx, len(idx)))
    return out
