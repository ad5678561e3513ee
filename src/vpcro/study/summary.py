"""The study's summary as types: every figure of ``summary.json``, for the report and the CLI.

The study computes a ``Summary`` (``vpcro.study.metrics.summarize``); ``Summary.to_dict`` is
``summary.json``. States of charge are floats here and strings only in the JSON ("0.9"), where a
key must be a string.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Mapping

from ..core.network import Network
from ..core.vehicles import CONVENTIONAL, Prices, Vehicle
from ..core.vocabulary import PROVENANCE_KEYS, provenance
from .cases import TOLERANCE, TOLERANCE_TEXT, Case

#: The provenance ``summary.json``'s network block has after the sizes: its name and source come
#: first (with fallbacks when the metadata has none), and it never had the description.
SUMMARY_PROVENANCE: tuple[str, ...] = tuple(
    k for k in PROVENANCE_KEYS if k not in ("name", "description", "source"))

#: How the study's figures are defined, written into ``summary.json`` and the report.
DEFINITIONS: Mapping[str, str] = {
    "changed": "the least-cost route is strictly cheaper for the vehicle than the other "
               f"strategy's route (cost_least < cost_other * (1 - {TOLERANCE_TEXT})); ties "
               "never count",
    "saving": "(cost_other - cost_least) / cost_other, in percent; averages and maxima are over "
              "changed pairs only, as in the paper",
    "pairs": "every ordered origin-destination pair of distinct nodes (origins sampled with a "
             "seed when --origins is given); every pair is routed by all three strategies",
    "traffic_shares": "the mean route's composition: mean miles (hours) in each traffic class "
                      "over mean miles (hours), per strategy",
    "soc_changed": "the route that is least cost at the highest SOC costs strictly more at the "
                   "lower SOC than the lower SOC's least-cost route",
    "minutes_per_usd_saved": "over the pairs whose least-cost route is changed against the "
                             "shortest-time route: the least-cost route's extra minutes over "
                             "the shortest-time route's, per dollar it saves; quartiles read "
                             "off fixed bins 1.2 % wide (exact whatever the chunking)",
    "changed_at_value_of_time": "at a value of time v ($/h), the route of least money + v x "
                                "hours is strictly below the shortest-time route's money + v x "
                                "hours (within the same tolerance), or is within a battery "
                                "electric vehicle's charge where that route is not; at v = 0 "
                                "it is the changed share against the shortest-time route. Exact "
                                "for fixed-cost vehicles; a plug-in hybrid's pairs are decided "
                                "by exact bounds, those they leave open by the exact search on "
                                "a hashed sample of them (low_pct and high_pct bound the share "
                                "exactly; exact is true when every open pair was searched)",
    "cost": "electricity and gasoline at the given prices, by the model of docs/model.md "
            "(plug-in hybrids use the battery first; battery electric routes beyond the usable "
            "energy are priced and counted as infeasible)",
}

def soc_key(soc: float) -> str:
    """A state of charge as a ``summary.json`` key: ``0.9`` -> ``"0.9"``.

    Parameters
    ----------
    soc : float
        The state of charge.

    Returns
    -------
    str
        Its shortest spelling when that reads back as the same float, else its ``repr``, so two
        SOCs never share a key.
    """
    short = f"{soc:g}"
    return short if float(short) == soc else repr(float(soc))


def _at_soc(values: Mapping[float, float], soc: float) -> float | None:
    hit = values.get(soc)
    if hit is not None:
        return hit
    return next((v for s, v in values.items() if math.isclose(s, soc, rel_tol=0.0,
                                                              abs_tol=TOLERANCE)), None)


@dataclass(frozen=True)
class ChangedRoutes:
    """The least-cost route against another strategy's route, over one case's pairs.

    Attributes
    ----------
    changed_pct : float
        Share of the pairs whose least-cost route is strictly cheaper, in percent.
    changed_pairs : int
        How many pairs that is.
    avg_saving_pct, max_saving_pct : float
        Mean and largest saving over those pairs, in percent of the other route's cost (0 when
        none changed).
    """

    changed_pct: float
    changed_pairs: int
    avg_saving_pct: float
    max_saving_pct: float


@dataclass(frozen=True)
class CaseSummary:
    """Every figure of one case over its pairs.

    Attributes
    ----------
    label : str
        The case's label (``Case.label``).
    pairs : int
        Its number of pairs.
    vs_shortest_distance, vs_shortest_time : ChangedRoutes
        The least-cost route against the shortest-distance and the shortest-time route.
    traffic_shares : dict
        ``"distance"`` or ``"time"`` -> strategy -> traffic class -> share (0-1) of the mean
        route's miles or hours.
    mean_distance_mi, mean_time_h, mean_cost_usd, infeasible_pct : dict
        Strategy -> the mean route's miles, hours and dollars, and the percentage of its routes
        that cannot be driven without charging.
    minutes_per_usd_saved : dict
        Over the pairs changed against the fastest route: ``pairs`` and the ``p25``,
        ``median`` and ``p75`` of the least-cost route's extra minutes per dollar saved (None
        with no such pair).
    value_of_time : dict of str to dict
        Value of time (``"5"``, $/h) -> the share of pairs changed against the fastest route
        (``timevalue.level_share``); empty when the study has no levels.
    """

    label: str
    pairs: int
    vs_shortest_distance: ChangedRoutes
    vs_shortest_time: ChangedRoutes
    traffic_shares: dict[str, dict[str, dict[str, float]]]
    mean_distance_mi: dict[str, float]
    mean_time_h: dict[str, float]
    mean_cost_usd: dict[str, float]
    infeasible_pct: dict[str, float]
    minutes_per_usd_saved: dict[str, Any] = field(default_factory=dict)
    value_of_time: dict[str, dict[str, Any]] = field(default_factory=dict)

    def vs(self, other: str) -> ChangedRoutes:
        """The comparison with the ``"distance"`` or ``"time"`` strategy's route.

        Parameters
        ----------
        other : str
            ``"distance"`` or ``"time"``.

        Returns
        -------
        ChangedRoutes
            ``vs_shortest_distance`` or ``vs_shortest_time``.
        """
        return getattr(self, f"vs_shortest_{other}")


@dataclass(frozen=True)
class SocStudy:
    """How often one vehicle's least-cost route changes when it starts with less charge.

    Attributes
    ----------
    reference_soc : float
        The vehicle's highest state of charge among the cases, whose routes are the reference.
    changed_pct : dict of float to float
        Each lower SOC -> the percentage of pairs whose reference route costs strictly more at
        that SOC than that SOC's own least-cost route; highest SOC first.
    """

    reference_soc: float
    changed_pct: dict[float, float]

    def changed_pct_at(self, soc: float) -> float | None:
        """The share of routes changed at ``soc`` (within ``TOLERANCE``), or None when not
        studied.

        Parameters
        ----------
        soc : float
            A lower state of charge.

        Returns
        -------
        float or None
            The percentage, or None when the vehicle was not studied at ``soc``.
        """
        return _at_soc(self.changed_pct, soc)

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s entry of the vehicle.

        Returns
        -------
        dict
            The SOCs as string keys (``soc_key``).
        """
        return {"reference_soc": self.reference_soc,
                "changed_pct": {soc_key(s): v for s, v in self.changed_pct.items()}}


@dataclass(frozen=True)
class NetworkInfo:
    """The network a study ran on: its name, file, size and provenance.

    Attributes
    ----------
    name, source : Any
        The metadata's name and source, else the network file's name and path.
    file : str
        The network file's name ("" for a network built in memory).
    nodes, segments : int
        Its size.
    road_mi : float
        Miles of directed segments (each direction of a street counted).
    provenance : dict
        The network's metadata among ``PROVENANCE_KEYS`` (``vpcro.core.vocabulary``).
    """

    name: Any
    file: str
    source: Any
    nodes: int
    segments: int
    road_mi: float
    provenance: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_network(cls, net: Network) -> NetworkInfo:
        """The information of ``net``.

        Parameters
        ----------
        net : Network
            The study's network.

        Returns
        -------
        NetworkInfo
        """
        meta = net.metadata
        return cls(name=meta.get("name", Path(net.source).name), file=Path(net.source).name,
                   source=meta.get("source", net.source), nodes=net.n_nodes,
                   segments=net.n_segments, road_mi=float(net.length_mi.sum()),
                   provenance=provenance(meta))

    @property
    def description(self) -> str | None:
        """The metadata's description, when it has one as text."""
        text = self.provenance.get("description")
        return text if isinstance(text, str) else None

    @property
    def attribution(self) -> Any:
        """The attribution the data asks for, or None."""
        return self.provenance.get("attribution")

    @property
    def licence(self) -> Any:
        """The data's licence, or None."""
        return self.provenance.get("licence")

    @property
    def traffic(self) -> Any:
        """Where the traffic classes come from, or None when the metadata does not say."""
        return self.provenance.get("traffic")

    @property
    def period(self) -> Any:
        """The traffic period the network was loaded with (its metadata's ``period``), or
        None for a network without periods."""
        return self.provenance.get("period")

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s network block.

        Returns
        -------
        dict
            The name, file, source and sizes, then the provenance among
            ``SUMMARY_PROVENANCE`` that the network has.
        """
        return {"name": self.name, "file": self.file, "source": self.source,
                "nodes": self.nodes, "segments": self.segments, "road_mi": self.road_mi,
                **provenance(self.provenance, SUMMARY_PROVENANCE)}


@dataclass(frozen=True)
class PaperGroup:
    """The paper's figures against the shortest-distance route, for one group of vehicles.

    Attributes
    ----------
    changed_pct, avg_saving_pct, max_saving_pct : float
        Pairs changed, and the mean and largest saving over them, in percent.
    """

    changed_pct: float
    avg_saving_pct: float
    max_saving_pct: float


@dataclass(frozen=True)
class PaperNumbers:
    """The paper's reported numbers (Qiao and Karabasoglu, Section 4), for the comparison.

    Attributes
    ----------
    vs_shortest_distance : dict of str to PaperGroup
        ``"CV"`` and ``"electrified"`` against the shortest-distance route.
    vs_shortest_time_changed_pct : dict of str to float
        ``"CV"`` and ``"electrified"``: pairs changed against the shortest-time route.
    soc_changed_pct : dict of float to float
        The PHEV20 from SOC 0.9: each lower SOC -> pairs whose route changes.
    """

    #: The vehicle and reference SOC of the paper's state-of-charge study.
    SOC_VEHICLE: ClassVar[str] = "PHEV20"
    SOC_REFERENCE: ClassVar[float] = 0.9

    vs_shortest_distance: dict[str, PaperGroup]
    vs_shortest_time_changed_pct: dict[str, float]
    soc_changed_pct: dict[float, float]

    @staticmethod
    def group(vehicle: Vehicle) -> str:
        """The paper's group of ``vehicle``: ``"CV"`` or ``"electrified"``.

        Parameters
        ----------
        vehicle : Vehicle

        Returns
        -------
        str
        """
        return "CV" if vehicle.kind == CONVENTIONAL else "electrified"

    def changed_pct(self, other: str, vehicle: Vehicle) -> float:
        """The paper's share of changed pairs for ``vehicle``'s group.

        Parameters
        ----------
        other : str
            ``"distance"`` or ``"time"``: the strategy the least-cost route is compared with.
        vehicle : Vehicle

        Returns
        -------
        float
            In percent.
        """
        if other == "distance":
            return self.vs_shortest_distance[self.group(vehicle)].changed_pct
        # The paper: "about 45% and 85% of the trips ... for CV and electrified vehicles".
        return self.vs_shortest_time_changed_pct[self.group(vehicle)]

    def soc_changed_pct_for(self, vehicle: str, reference_soc: float, soc: float) -> float | None:
        """The paper's share of routes changed at ``soc``, if it studied this case.

        Parameters
        ----------
        vehicle : str
            The vehicle's name.
        reference_soc, soc : float
            The study's reference SOC for the vehicle and the lower SOC.

        Returns
        -------
        float or None
            In percent, or None unless the paper studied ``vehicle`` from ``reference_soc``
            down to ``soc`` (SOCs within ``TOLERANCE``).
        """
        if vehicle != self.SOC_VEHICLE or abs(reference_soc - self.SOC_REFERENCE) >= TOLERANCE:
            return None
        return _at_soc(self.soc_changed_pct, soc)

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``'s paper block.

        Returns
        -------
        dict
            The SOCs as string keys (``soc_key``).
        """
        return {"vs_shortest_distance": {g: dataclasses.asdict(v)
                                         for g, v in self.vs_shortest_distance.items()},
                "vs_shortest_time_changed_pct": dict(self.vs_shortest_time_changed_pct),
                "soc_changed_pct": {soc_key(s): v for s, v in self.soc_changed_pct.items()}}


PAPER = PaperNumbers(
    vs_shortest_distance={"CV": PaperGroup(81.0, 15.0, 60.0),
                          "electrified": PaperGroup(58.0, 6.0, 30.0)},
    vs_shortest_time_changed_pct={"CV": 45.0, "electrified": 85.0},
    soc_changed_pct={0.6: 3.0, 0.4: 10.0},
)


@dataclass(frozen=True)
class Summary:
    """Every figure of a study, recomputable from its pairs; ``to_dict`` is ``summary.json``.

    Attributes
    ----------
    network : NetworkInfo
    prices : Prices
        The energy prices every route is priced at.
    origins : int
        How many origins were studied.
    pairs : int
        Pairs per case.
    sampled : bool
        Whether the origins are a sample of the nodes.
    seed : int or None
        The sample's seed (None when every node is an origin).
    definitions : dict of str to str
        What each figure means, by name.
    vehicles : dict
        Vehicle name -> SOC -> ``CaseSummary``, in the cases' order.
    soc_study : dict of str to SocStudy
        The vehicles studied at more than one SOC.
    paper : PaperNumbers
        The paper's numbers to compare with.
    values_of_time : tuple of float
        The value-of-time levels studied ($/h; ``CaseSummary.value_of_time``), ascending.
    """

    network: NetworkInfo
    prices: Prices
    origins: int
    pairs: int
    sampled: bool
    seed: int | None
    definitions: dict[str, str]
    vehicles: dict[str, dict[float, CaseSummary]]
    soc_study: dict[str, SocStudy]
    paper: PaperNumbers = PAPER
    values_of_time: tuple[float, ...] = ()

    def for_case(self, case: Case) -> CaseSummary:
        """The figures of ``case``.

        Parameters
        ----------
        case : Case

        Returns
        -------
        CaseSummary

        Raises
        ------
        KeyError
            When the study has no such case.
        """
        return self.vehicles[case.vehicle.name][case.soc]

    def to_dict(self) -> dict[str, Any]:
        """``summary.json``: plain JSON values, SOCs as string keys (``soc_key``).

        Returns
        -------
        dict
        """
        return {
            "network": self.network.to_dict(),
            "prices": {"electricity_usd_per_kwh": self.prices.electricity_usd_per_kwh,
                       "gasoline_usd_per_gal": self.prices.gasoline_usd_per_gal,
                       "toll_rate_usd_per_mi": self.prices.toll_rate_usd_per_mi},
            "origins": self.origins,
            "pairs": self.pairs,
            "sampled": self.sampled, "seed": self.seed,
            "definitions": dict(self.definitions),
            "vehicles": {name: {"soc": {soc_key(s): dataclasses.asdict(m)
                                        for s, m in socs.items()}}
                         for name, socs in self.vehicles.items()},
            "soc_study": {name: s.to_dict() for name, s in self.soc_study.items()},
            "paper": self.paper.to_dict(),
            "values_of_time_usd_per_h": list(self.values_of_time),
        }
