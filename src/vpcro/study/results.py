"""What a study computed: the result, its map trips and each battery's reach, for the report."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from .._errors import VpcroError
from ..core.network import Network
from ..core.vehicles import Prices
from .cases import Case
from .chunks import Chunk, wide_pairs
from .summary import Summary

if TYPE_CHECKING:
    from ..core.results import Route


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


@dataclass(frozen=True)
class TollStudy:
    """The same study at another toll rate (``study.tolls``), for the report's side by side.

    Attributes
    ----------
    rate : float
        Its toll rate, $ per tolled mile.
    source : str
        Where the rate comes from.
    tolled_segments : int
        How many of the network's segments are tolled.
    summary : Summary
        Its figures (often on a sample of the origins: the summary says).
    """

    rate: float
    source: str
    tolled_segments: int
    summary: Summary

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s ``compared_tolls``: the rate, its source, and the study's figures
        without what the main study's say already."""
        return {"toll_rate_usd_per_mi": self.rate, "toll_rate_source": self.source,
                "tolled_segments": self.tolled_segments,
                **{k: v for k, v in self.summary.to_dict().items()
                   if k not in ("definitions", "paper")}}


#: The savings histograms' bins: ``SAVING_BINS`` bins of ``SAVING_BIN_PCT`` percent from 0 to
#: 100 %, the last one closed (a saving of exactly 100 % is in it). Counts merge exactly, so the
#: savings' quartiles come out the same whatever the chunking of the study.
SAVING_BIN_PCT = 0.01
SAVING_BINS = 10_000


def saving_bins(saving_pct: np.ndarray) -> np.ndarray:
    """The histogram bin of each saving (in percent, 0-100).

    Parameters
    ----------
    saving_pct : numpy.ndarray

    Returns
    -------
    numpy.ndarray
        Bin indices, 0 to ``SAVING_BINS - 1``.
    """
    return np.minimum((np.asarray(saving_pct) / SAVING_BIN_PCT).astype(np.int64),
                      SAVING_BINS - 1)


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
    summary : Summary
        Every figure of ``summary.json``.
    samples : dict of str to Sample
        The report's map trips, by key (``"cv_hev"``, ``"phev_soc"``).
    reach : tuple of BatteryReach
        Each plug-in case below its vehicle's highest SOC.
    chunks : tuple of Chunk or None
        Every chunk of pairs (``study.chunks``), when the study kept them
        (``run_study(..., keep_pairs=True)``); else None.
    periods : dict of str to Summary
        The same study at other traffic periods of the network (period name -> its summary;
        often on a sample of the origins: each summary says), for the report's comparison.
    tolls : TollStudy or None
        The same study at another toll rate (``study.tolls``), when one was asked for.
    sink_seconds : float
        Seconds the study's sink spent on its chunks (writing the pairs dataset), over all
        processes (those of chunks resumed from a checkpoint included).
    chunks_resumed, chunks_computed : int
        Chunks taken from an earlier run's checkpoint (``study.checkpoint``), and computed.
    chunks_redone : dict of str to int
        Chunks the checkpoint recorded that were computed again since their record or parts did
        not check out, by reason.
    adoption : mapping or None
        An adoption study's summary of the same network, for the report's section beside the
        paper (``StudyOptions.adoption``); None when none was given.
    saving_counts : dict of str to numpy.ndarray
        Baseline strategy (``"distance"``, ``"time"``) -> ``(cases, SAVING_BINS)`` counts of the
        changed pairs' savings by bin (``saving_bins``), per case in ``cases``' order.
    """

    net: Network
    cases: list[Case]
    prices: Prices
    origins: np.ndarray
    summary: Summary
    samples: dict[str, Sample] = field(default_factory=dict)
    reach: tuple[BatteryReach, ...] = ()
    saving_counts: dict[str, np.ndarray] = field(default_factory=dict)
    chunks: tuple[Chunk, ...] | None = None
    sink_seconds: float = 0.0
    periods: dict[str, Summary] = field(default_factory=dict)
    tolls: TollStudy | None = None
    chunks_resumed: int = 0
    chunks_computed: int = 0
    chunks_redone: dict[str, int] = field(default_factory=dict)
    adoption: Mapping[str, Any] | None = None

    @cached_property
    def pairs(self) -> dict[str, np.ndarray]:
        """Every pair kept, one row per pair and case (``chunks.wide_pairs``).

        Raises
        ------
        VpcroError
            When the study did not keep its pairs.
        """
        if self.chunks is None:
            raise VpcroError("this study did not keep its pairs: run it with keep_pairs=True, "
                             "or read the pairs dataset it wrote")
        return wide_pairs(self.net, self.cases, self.chunks)

    def __repr__(self) -> str:
        return (f"StudyResult(network={self.summary.network.name!r}, cases={len(self.cases)}, "
                f"origins={len(self.origins)}, pairs={self.summary.pairs})")
