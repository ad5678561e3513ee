"""The study's figures as exactly mergeable tallies: counts, fixed-point sums, maxima and
histograms per case, plus the candidates for the report's map trips.

A chunk of pairs gives a ``Tally``; tallies of any chunking merge (``Tally.merge``) into the same
one, bit for bit, because nothing in them depends on the order of the pairs: counts and maxima
do not, and sums are of integers, each value rounded once to a multiple of ``2**-FIXED_BITS``
(``fixed_sum``). The summary (``study.metrics``) is computed from the merged tally alone.
"""

from __future__ import annotations

import base64
import zlib
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from .._errors import VpcroError
from .pricing import SUM_NAMES
from .cases import BASELINES, STRATEGIES, Case, reference_cases
from .results import SAVING_BINS, saving_bins
from .timevalue import MINUTE_BINS, MINUTES_COLUMN, minute_bins, tally_counts

#: Sums are kept in units of ``2**-FIXED_BITS``: below float64's resolution for any value from
#: 2**-4 up, so a mean is what float64 arithmetic gives, to its last digit or so.
FIXED_BITS = 56
_HIGH_BITS = 24  # the whole units of 2**-24 in one limb, the rest (32 bits) in the other
_BLOCK = 1 << 14  # values summed at a time


#: How many pairs, of the CV's largest savings where its route, the HEV's and the shortest one
#: are three routes, are kept as candidates for that map trip.
CANDIDATES = 200


def fixed_sum(values: np.ndarray) -> int:
    """The sum of ``values`` in units of ``2**-FIXED_BITS``, exactly (as a Python int).

    Each value is first rounded to a whole number of units, on its own, so the sum does not
    depend on which other values it is summed with, nor in what order: a chunked study's sums
    merge into the same total.
    """
    x = np.asarray(values).reshape(-1)
    shift = FIXED_BITS - _HIGH_BITS
    total = 0
    # Block by block, so that the scratch arrays stay in the cache: fresh arrays the size of a
    # chunk's column cost more in page faults than the arithmetic.
    for start in range(0, len(x), _BLOCK):
        y = np.multiply(x[start:start + _BLOCK], float(2 ** _HIGH_BITS), dtype=float)  # exact
        high = np.floor(y)
        with np.errstate(invalid="ignore"):  # infinities are refused below
            y -= high  # exact, in [0, 1)
        y *= float(2 ** shift)
        np.rint(y, out=y)
        largest = max(float(high.max()), -float(high.min()))  # NaN if any is
        if not np.isfinite(largest):
            raise VpcroError("a study figure is not a finite number (are the prices within "
                             "range?)")
        # Both limbs are whole numbers held as floats: their sums are exact while every
        # partial sum stays below 2**53; larger values are summed as Python ints.
        if largest < 2.0 ** 52 / _BLOCK:
            total += int(high.sum()) << shift
        else:
            total += sum(int(h) for h in high) << shift
        total += int(y.sum())
    return total


def from_fixed(total: int) -> float:
    """A ``fixed_sum`` back in its unit (correctly rounded)."""
    return total / (1 << FIXED_BITS)


def _packed(counts: np.ndarray) -> str:
    """A histogram's counts as text: little-endian int64, deflated, in base64. A checkpoint
    record holds every case's, for every chunk; as a JSON list they were five times the size
    and took the run's own process 10 ms a chunk to write."""
    raw = np.ascontiguousarray(counts, dtype="<i8").tobytes()
    return base64.b64encode(zlib.compress(raw, 1)).decode("ascii")


def _unpacked(text: str | list, bins: int = SAVING_BINS) -> np.ndarray:
    """The counts ``_packed`` wrote (or a plain list of them), ``bins`` of them."""
    if isinstance(text, list):
        return np.asarray(text, dtype=np.int64)
    inflate = zlib.decompressobj()
    try:  # at most the bins a histogram has: a record cannot inflate to more
        raw = inflate.decompress(base64.b64decode(text, validate=True), 8 * bins)
    except zlib.error as exc:
        raise ValueError(f"a histogram's counts do not inflate: {exc}") from None
    if len(raw) != 8 * bins or inflate.unconsumed_tail or not inflate.eof:
        raise ValueError(f"a histogram holds {bins} counts")
    return np.frombuffer(raw, dtype="<i8").astype(np.int64)


@dataclass
class CaseTally:
    """One case's tallies over some pairs.

    Attributes
    ----------
    pairs : int
    sums : dict of str to int
        Fixed-point sums: ``{strategy}_{name}`` (``SUM_NAMES``), ``{strategy}_cost_usd``, and
        ``saving_vs_{baseline}_pct`` over the changed pairs.
    counts : dict of str to int
        ``changed_vs_{baseline}``, ``infeasible_{strategy}``, ``changed_vs_top_soc``,
        ``gasoline`` (least-cost routes that burn gasoline) and the value-of-time levels'
        (``timevalue.tally_counts``).
    maxima : dict of str to float
        ``saving_vs_{baseline}_pct`` (0 with no changed pair) and ``cost_distance_mi`` (the
        longest least-cost trip; 0 with no pair).
    savings : dict of str to numpy.ndarray
        Baseline -> counts of the changed pairs' savings by bin (``results.saving_bins``).
    minutes : numpy.ndarray
        Counts of the pairs changed against the fastest route by their minutes per dollar saved
        (``timevalue.minute_bins``).
    """

    pairs: int = 0
    sums: dict[str, int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    maxima: dict[str, float] = field(default_factory=dict)
    savings: dict[str, np.ndarray] = field(default_factory=dict)
    minutes: np.ndarray = field(default_factory=lambda: np.zeros(MINUTE_BINS, dtype=np.int64))

    @classmethod
    def of(cls, cols: Mapping[str, np.ndarray], route_sums: Mapping[str, int]) -> CaseTally:
        """The tally of one case's columns of a chunk (``chunks.Chunk``).

        Parameters
        ----------
        cols : mapping of str to numpy.ndarray
            The case's columns (``Chunk.cases[i]``).
        route_sums : mapping of str to int
            The fixed-point sums ``{strategy}_{name}`` of every strategy's routes (those of the
            least-cost routes are the case's).

        Returns
        -------
        CaseTally
        """
        pairs = len(cols["cost_cost_usd"])
        sums = dict(route_sums)
        sums.update({f"{s}_cost_usd": fixed_sum(cols[f"{s}_cost_usd"]) for s in STRATEGIES})
        counts = {f"infeasible_{s}": int(pairs - np.count_nonzero(cols[f"{s}_feasible"]))
                  for s in STRATEGIES}
        maxima: dict[str, float] = {}
        savings: dict[str, np.ndarray] = {}
        for other in BASELINES:
            moved = cols[f"changed_vs_{other}"]
            saving = cols[f"saving_vs_{other}_pct"][moved]
            sums[f"saving_vs_{other}_pct"] = fixed_sum(saving)
            counts[f"changed_vs_{other}"] = int(np.count_nonzero(moved))
            maxima[f"saving_vs_{other}_pct"] = float(saving.max()) if len(saving) else 0.0
            savings[other] = np.bincount(saving_bins(saving), minlength=SAVING_BINS)
        counts["changed_vs_top_soc"] = int(np.count_nonzero(cols["changed_vs_top_soc"]))
        counts["gasoline"] = int(np.count_nonzero(cols["cost_gal"] > 0))
        counts.update(tally_counts(cols))
        trips = cols["cost_distance_mi"]
        maxima["cost_distance_mi"] = float(trips.max()) if len(trips) else 0.0
        per_usd = cols[MINUTES_COLUMN][cols["changed_vs_time"]]
        minutes = np.bincount(minute_bins(per_usd), minlength=MINUTE_BINS)
        return cls(pairs, sums, counts, maxima, savings, minutes)

    def merge(self, other: CaseTally) -> CaseTally:
        """The tally of both sets of pairs."""
        if not self.sums:
            return other
        if not other.sums:
            return self
        return CaseTally(
            self.pairs + other.pairs,
            {k: v + other.sums[k] for k, v in self.sums.items()},
            {k: v + other.counts[k] for k, v in self.counts.items()},
            {k: max(v, other.maxima[k]) for k, v in self.maxima.items()},
            {k: v + other.savings[k] for k, v in self.savings.items()},
            self.minutes + other.minutes)

    def to_dict(self) -> dict:
        """The tally as JSON values (exact: sums are integers, maxima finite floats)."""
        return {"pairs": self.pairs, "sums": self.sums, "counts": self.counts,
                "maxima": self.maxima,
                "savings": {k: _packed(v) for k, v in self.savings.items()},
                "minutes": _packed(self.minutes)}

    @classmethod
    def from_dict(cls, doc: Mapping) -> CaseTally:
        """The tally ``to_dict`` gave."""
        return cls(int(doc["pairs"]), {k: int(v) for k, v in doc["sums"].items()},
                   {k: int(v) for k, v in doc["counts"].items()},
                   {k: float(v) for k, v in doc["maxima"].items()},
                   {k: _unpacked(v) for k, v in doc["savings"].items()},
                   _unpacked(doc["minutes"], MINUTE_BINS))

    def mean(self, key: str) -> float:
        """A sum's mean over the pairs (0 with no pair)."""
        return from_fixed(self.sums[key]) / self.pairs if self.pairs else 0.0

    def pct(self, key: str) -> float:
        """A count's share of the pairs, in percent (0 with no pair)."""
        return 100.0 * self.counts[key] / self.pairs if self.pairs else 0.0


@dataclass
class Candidates:
    """Pairs the report's map trips are chosen from, kept so that they merge exactly.

    Attributes
    ----------
    cv : numpy.ndarray
        ``(m, 3)``: saving (%), origin and destination node of the CV's pairs with the largest
        savings against the shortest route among those where the HEV's least-cost route is
        neither the CV's nor the shortest one (any changed pair without an HEV), at most
        ``CANDIDATES``, largest first (then by origin, destination).
    soc : tuple of int or None
        The first pair (by origin, destination) whose least-cost route changes at the SOC
        vehicle's lowest SOC, or None.
    """

    cv: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    soc: tuple[int, int] | None = None

    @staticmethod
    def _top(rows: np.ndarray) -> np.ndarray:
        order = np.lexsort((rows[:, 2], rows[:, 1], -rows[:, 0]))
        return rows[order[:CANDIDATES]]

    def merge(self, other: Candidates) -> Candidates:
        """The candidates of both sets of pairs."""
        socs = [s for s in (self.soc, other.soc) if s is not None]
        return Candidates(self._top(np.concatenate([self.cv, other.cv])),
                          min(socs) if socs else None)


def sample_cases(cases: Sequence[Case]) -> tuple[int | None, int | None, int | None]:
    """The cases the map trips come from: the CV's and the HEV's (first of each), and the
    lowest SOC of the first vehicle studied at several SOCs (None where absent)."""
    by_name = {c.vehicle.name: i for i, c in reversed(list(enumerate(cases)))}
    low = None
    for name, ref in reference_cases(cases).items():
        mine = [i for i, c in enumerate(cases) if c.vehicle.name == name and i != ref]
        if mine:
            socs = sorted((cases[i].soc for i in mine))
            low = next(i for i in mine if cases[i].soc == socs[0])
            break
    return by_name.get("CV"), by_name.get("HEV"), low


def _three_way_rows(chunk, cv: int, hev: int | None) -> np.ndarray:
    """The map candidates of one chunk: (CV saving %, origin, destination) of the pairs where
    the CV's least-cost route, the HEV's and the shortest route are three routes.

    The CV's largest savings alone are no such pairs on a network where the CV gains most by
    a motorway the HEV has no use for: there the HEV's route is the shortest one on all of
    them (Porto all roads: the 200 largest of 60 origins). So the HEV's route must not be the
    shortest one, nor the CV's (a difference in any of the route's sums tells them apart).
    Without an HEV, the pairs whose CV route changed.
    """
    cols = chunk.cases[cv]
    keep = cols["changed_vs_distance"].copy()
    if hev is not None:
        other = chunk.cases[hev]
        apart = np.zeros(len(keep), dtype=bool)
        for name in SUM_NAMES:
            apart |= cols[f"cost_{name}"] != other[f"cost_{name}"]
        keep = ~cols["cost_is_distance"] & ~other["cost_is_distance"] & apart
    at = np.flatnonzero(keep)
    return np.column_stack([cols["saving_vs_distance_pct"][at], chunk.origin[at],
                            chunk.destination[at]]).astype(float)


@dataclass
class Tally:
    """Every case's tally and the map candidates, over some chunks.

    Attributes
    ----------
    cases : list of CaseTally
        In the study's case order.
    candidates : Candidates
    chunks : int
        How many chunks were merged.
    """

    cases: list[CaseTally]
    candidates: Candidates = field(default_factory=Candidates)
    chunks: int = 0

    @classmethod
    def empty(cls, n_cases: int) -> Tally:
        """The tally of no pairs."""
        return cls([CaseTally() for _ in range(n_cases)])

    @classmethod
    def of(cls, chunk, cases: Sequence[Case]) -> Tally:
        """The tally of one ``chunks.Chunk``."""
        cv, hev, low = sample_cases(cases)
        cand = Candidates()
        if cv is not None:
            cand.cv = Candidates._top(_three_way_rows(chunk, cv, hev))
        if low is not None:
            hit = np.flatnonzero(chunk.cases[low]["changed_vs_top_soc"])
            if len(hit):  # the chunk's pairs are in (origin, destination) order
                cand.soc = (int(chunk.origin[hit[0]]), int(chunk.destination[hit[0]]))
        # The sums of the shortest routes are every case's; the least-cost ones, every case's
        # with the same trees.
        shared = {key: fixed_sum(col) for key, col in chunk.routes.items()}
        cost_names = [f"cost_{name}" for name in SUM_NAMES]
        least: dict[int, dict[str, int]] = {}
        tallies = []
        for i, cols in enumerate(chunk.cases):
            j = chunk.tree_case[i]
            if j not in least:
                least[j] = {c: fixed_sum(cols[c]) for c in cost_names}
            tallies.append(CaseTally.of(cols, {**shared, **least[j]}))
        return cls(tallies, cand, 1)

    @property
    def pairs(self) -> int:
        """The pairs tallied (per case)."""
        return self.cases[0].pairs if self.cases else 0

    def to_dict(self) -> dict:
        """The tally as JSON values, from which ``from_dict`` makes it again, bit for bit."""
        soc = self.candidates.soc
        return {"cases": [c.to_dict() for c in self.cases], "chunks": self.chunks,
                "candidates": {"cv": self.candidates.cv.tolist(),
                               "soc": list(soc) if soc is not None else None}}

    @classmethod
    def from_dict(cls, doc: Mapping) -> Tally:
        """The tally ``to_dict`` gave."""
        cand = doc["candidates"]
        cv = np.asarray(cand["cv"], dtype=float).reshape(-1, 3)
        soc = tuple(int(x) for x in cand["soc"]) if cand["soc"] is not None else None
        return cls([CaseTally.from_dict(c) for c in doc["cases"]], Candidates(cv, soc),
                   int(doc["chunks"]))

    def merge(self, other: Tally) -> Tally:
        """The tally of both sets of chunks."""
        return Tally([a.merge(b) for a, b in zip(self.cases, other.cases)],
                     self.candidates.merge(other.candidates), self.chunks + other.chunks)
