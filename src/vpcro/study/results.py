"""What a study computed: the result, its map trips and each battery's reach, for the report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.network import Network
from ..core.vehicles import Prices
from .cases import Case
from .summary import Summary

if TYPE_CHECKING:
    from ..core.routes import Route


@dataclass(frozen=True)
class Sample:
    """One trip drawn for a map figure: the routes to compare, each priced for its case.

    Attributes
    ----------
    title : str
    origin, destination : Any
        Node ids.
    routes : dict of str to Route
        Legend label -> route.
    states : tuple of Case
        The vehicle states the routes are priced for, each once; empty when they all share one.
    repriced : dict of str to tuple of Route
        Legend label -> the route priced for each of ``states`` (``vpcro.study.samples``).
    """

    title: str
    origin: Any
    destination: Any
    routes: dict[str, Route]
    states: tuple[Case, ...] = ()
    repriced: dict[str, tuple[Route, ...]] = field(default_factory=dict)


@dataclass(frozen=True)
class BatteryReach:
    """How far a plug-in case's battery reaches against how long its least-cost trips are: a
    lower state of charge can only change the routes the battery does not cover.

    Attributes
    ----------
    case : Case
    usable_kwh : float
        Battery energy usable at the case's SOC.
    electric_mi : tuple of float
        The fewest and the most miles on that energy, over the traffic classes.
    mean_trip_mi, longest_trip_mi : float or None
        The mean and the longest least-cost trip (None when the case has no pairs).
    gasoline_pct : float or None
        Share of the least-cost trips that burn gasoline, in percent.
    """

    case: Case
    usable_kwh: float
    electric_mi: tuple[float, float]
    mean_trip_mi: float | None = None
    longest_trip_mi: float | None = None
    gasoline_pct: float | None = None


@dataclass
class StudyResult:
    """Everything a study computed.

    Attributes
    ----------
    net : Network
    cases : list of Case
    prices : Prices
    origins : numpy.ndarray
        Node indices of the origins.
    pairs : dict of str to numpy.ndarray
        One row per pair x case, as columns (case by case, in ``cases``' order).
    summary : Summary
        Every figure of ``summary.json``.
    samples : dict of str to Sample
        The report's map trips, by key (``"cv_hev"``, ``"phev_soc"``).
    reach : tuple of BatteryReach
        Each plug-in case below its vehicle's highest SOC.
    """

    net: Network
    cases: list[Case]
    prices: Prices
    origins: np.ndarray
    pairs: dict[str, np.ndarray]
    summary: Summary
    samples: dict[str, Sample] = field(default_factory=dict)
    reach: tuple[BatteryReach, ...] = ()

    def __repr__(self) -> str:
        return (f"StudyResult(network={self.summary.network.name!r}, cases={len(self.cases)}, "
                f"origins={len(self.origins)}, pairs={self.summary.pairs})")
