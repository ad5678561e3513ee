"""The study's result types, shared by ``study`` (computing it) and ``report`` (showing it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.network import Network
from ..core.routes import Route
from ..core.vehicles import Prices, Vehicle

STRATEGIES: tuple[str, ...] = ("distance", "time", "cost")

#: The paper's reported numbers (Qiao and Karabasoglu, Section 4), for the report's comparison.
PAPER = {
    "vs_shortest_distance": {
        "CV": {"changed_pct": 81.0, "avg_saving_pct": 15.0, "max_saving_pct": 60.0},
        "electrified": {"changed_pct": 58.0, "avg_saving_pct": 6.0, "max_saving_pct": 30.0},
    },
    "vs_shortest_time_changed_pct": {"CV": 45.0, "electrified": 85.0},
    "soc_changed_pct": {"0.6": 3.0, "0.4": 10.0},
}


@dataclass(frozen=True)
class Case:
    """One vehicle at one starting state of charge."""

    vehicle: Vehicle
    soc: float

    @property
    def label(self) -> str:
        if not self.vehicle.uses_battery:
            return self.vehicle.name
        # Whole percents as before ("90%"); finer SOCs keep their digits, so labels stay distinct.
        pct = f"{self.soc:.0%}" if round(self.soc, 2) == self.soc else f"{100 * self.soc:.6g}%"
        return f"{self.vehicle.name} @ {pct}"


@dataclass(frozen=True)
class Sample:
    """One trip drawn for a map figure: the routes to compare, each priced for its case."""

    title: str
    origin: Any
    destination: Any
    routes: dict[str, Route]  # legend label -> route


@dataclass
class StudyResult:
    """Everything a study computed; ``pairs`` holds one row per pair x case (column arrays)."""

    net: Network
    cases: list[Case]
    prices: Prices
    origins: np.ndarray
    pairs: dict[str, np.ndarray]
    summary: dict[str, Any]
    samples: dict[str, Sample] = field(default_factory=dict)
