"""The adoption study's loop: route the adopters, simulate, re-class, until the routes settle.

Per adoption level (percent of the trips that can adopt):

- Iteration 0 routes the adopters (vpcro's least-cost route for their vehicle and SOC) on the
  network's shipped classes of the period.
- Iteration k (1, 2, ...) simulates the demand with the adopters on the routes of iteration
  k - 1 and the other trips routed by SUMO, reads each segment's mean simulated speed in the
  period, and re-classes the segments by the **pivot-point method** of transport modelling: the
  simulation of the unchanged demand (level 0) is the model's own baseline, and a segment's
  speed ratio at the level is ``shipped_ratio x (sim_L_speed / sim_0_speed)``, clipped to
  [0, 1.5], so that level 0 gives the shipped classes to the bit. A segment no vehicle used at
  the level keeps its ratio; one used at the level but not in the baseline counts the baseline
  at free flow. The network keeps classes, not speeds, so a class's shipped ratio is the middle
  of its band of ratios (``representative_ratios``). The ratios are damped by the method of
  successive averages (iteration k's = previous + (new - previous) / k) and classed with the
  network's thresholds.
- The adopters are then routed again on those classes (each one's least-cost route), and the
  **relative gap** is measured, the convergence criterion of dynamic traffic assignment: the
  money the adopters pay on the routes just simulated, less what they would pay on their
  least-cost routes on the classes those routes produced, over the first (on the same classes,
  each for its own vehicle): how much the adopters could still save by changing route.
- **Route swapping** by the method of successive averages: of the adopters whose least-cost
  route differs from their route, a seeded share ``1 / (k + 1)`` moves to it at iteration k
  (the others keep theirs), so that the routes are the average of the first (iteration 0's)
  and of the k best responses. Without it every adopter jumps at once to the best route on
  classes that a few segments near a class threshold flip from one simulation to the next, and
  the share of changed routes never settles (the speed ratios' averaging alone shrinks those
  flips only as 1/k).
- It stops when the relative gap is at most ``tolerance`` (the residual), or after
  ``max_iterations``.

The levels after level 0 are independent of each other (each pivots on level 0's run): with
``jobs`` above 1 they run in a pool of processes, beside which level 0's demand is simulated
again with another SUMO seed (the **noise floor**: what the pivot makes of the simulation's own
randomness, with no adopter at all). Every result is computed from the inputs alone, never from
the order the work is done in: a study gives the same checkpoints and summary whatever ``jobs``.

Each finished (level, iteration) is a checkpoint folder ``levels/<L>/iter-<k>/`` of the output
folder, written whole (``_io.write_folder``) and read back by a rerun of the same study, which
computes only what is missing. Everything is seeded (the draw, SUMO's ``--seed``): a rerun gives
the same figures.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import shutil
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..._errors import VpcroError
from ..._io import file_sha256, write_folder
from ..._processes import WorkerPool, start_method, usable_cpus
from ...core.network import Network
from ...core.pricing import price_routes
from ...core.search import trees
from ...core.traffic import CLASSES, SPEED_MPH
from ...core.vehicles import DEFAULT_SOC, Prices
from ...formats.traffic_data import DEFAULT_THRESHOLDS, Bin, parse_clock
from . import simulate
from .fleet import Draw, Fleet, draw
from .scenario import Scenario, Trip, read_trips

DEFAULT_LEVELS = (0.0, 10.0, 25.0, 50.0, 100.0)
DEFAULT_TOLERANCE = 0.01
DEFAULT_MAX_ITERATIONS = 8
MAX_ITERATIONS = 50
MAX_LEVELS = 21
#: The clip of a re-classed speed ratio.
RATIO_CLIP = (0.0, 1.5)
#: Origins per batch of trees (bounds the memory of one routing pass).
ORIGINS_PER_BATCH = 64
CHECKPOINT_KIND = "adoption checkpoint"
#: Bumped when a checkpoint's meaning changes, so that an old one is not read as new.
ENGINE_VERSION = 3
CRITERION = ("relative gap: the adopters' money on the routes simulated, less on their least-cost "
             "routes on the classes those routes produced, over the first")
DAMPING = ("method of successive averages: at iteration k a seeded share 1/(k+1) of the adopters "
           "whose least-cost route changed move to it; the speed ratios are the average of the "
           "level's k simulations")
#: What the noise floor is, in the summary.
NOISE_FLOOR = ("level 0's unchanged demand simulated with another SUMO seed, re-classed through "
               "the same pivot on the level-0 run: the class changes and fleet figures the "
               "simulation's randomness alone makes")
NOISE_FOLDER = "noise-floor"
#: The level the noise floor's run is announced as (``Callbacks.step``).
NOISE_LEVEL = -1.0
#: The most processes ``jobs`` may ask for.
MAX_JOBS = 64


@dataclass(frozen=True)
class AdoptionOptions:
    """What an adoption study is run with (see the module docstring)."""

    fleet: Fleet
    levels: tuple[float, ...] = DEFAULT_LEVELS
    seed: int = 42
    period: str | None = None  # None: the scenario's
    tolerance: float = DEFAULT_TOLERANCE
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    prices: Prices = field(default_factory=Prices)


def parse_levels(text: str) -> tuple[float, ...]:
    """Adoption levels from ``--levels`` (percent, comma-separated, each 0 to 100), sorted,
    with 0 (the baseline every level is pivoted on) always among them.

    Raises
    ------
    VpcroError
        For a level that is not a number from 0 to 100, or more than ``MAX_LEVELS``.
    """
    levels = set()
    for part in text.split(","):
        if not part.strip():
            continue
        try:
            value = float(part.strip().rstrip("%"))
        except ValueError:
            value = math.nan
        if not 0 <= value <= 100:
            raise VpcroError(f"--levels: each level must be a percentage from 0 to 100, got "
                             f"{part.strip()!r}")
        levels.add(value)
    levels.add(0.0)
    if len(levels) > MAX_LEVELS:
        raise VpcroError(f"--levels: at most {MAX_LEVELS} levels, got {len(levels)}")
    return tuple(sorted(levels))


def check_options(options: AdoptionOptions) -> None:
    """Range-check the loop's numbers, one line for the first that is out of range."""
    if not 0 <= options.tolerance <= 1:
        raise VpcroError(f"--tolerance must be a share from 0 to 1, got {options.tolerance:g}")
    if not 1 <= options.max_iterations <= MAX_ITERATIONS:
        raise VpcroError(f"--max-iterations must be 1 to {MAX_ITERATIONS}, got "
                         f"{options.max_iterations}")
    if not 0 <= options.seed < 2 ** 32:
        raise VpcroError(f"--seed must be 0 to 2^32-1, got {options.seed}")


def level_name(level: float) -> str:
    """A level as its folder and the summary name it: ``10``, ``12.5``."""
    return f"{level:g}"


def thresholds_of(net: Network, period: str) -> tuple[float, float]:
    """The speed-ratio thresholds the network's period was classed with (its metadata), else
    ``DEFAULT_THRESHOLDS``."""
    meta = net.metadata or {}
    for applied in ((meta.get("traffic_data_by_period") or {}).get(period),
                    meta.get("traffic_data")):
        t = (applied or {}).get("thresholds") if isinstance(applied, dict) else None
        if isinstance(t, dict) and {"low_at_least", "average_at_least"} <= set(t):
            low, average = float(t["low_at_least"]), float(t["average_at_least"])
            if 1 > low > average > 0:
                return low, average
    return DEFAULT_THRESHOLDS


def period_bin(net: Network, scenario: Scenario, period: str) -> Bin:
    """The clock span of the period whose bins are averaged: the network's period's, else the
    scenario's span."""
    for p in (net.metadata or {}).get("traffic_periods") or ():
        if isinstance(p, dict) and p.get("name") == period and p.get("begin") and p.get("end"):
            span = (parse_clock(p["begin"], f"period {period}: begin"),
                    parse_clock(p["end"], f"period {period}: end"))
            if not (scenario.begin <= span[0] < span[1] <= scenario.end):
                raise VpcroError(f"the period {period} ({p['begin']}-{p['end']}) is not within "
                                 f"the scenario's span; choose another --period")
            return span
    return scenario.begin, scenario.end


def representative_ratios(thresholds: tuple[float, float]) -> np.ndarray:
    """Each class's speed ratio (by class code) where only classes are known: the middle of its
    band (low ``[t_low, 1]``, average ``[t_average, t_low)``, heavy ``[0, t_average)``)."""
    low, average = thresholds
    by_name = {"low": (low + 1) / 2, "average": (low + average) / 2, "heavy": average / 2}
    return np.array([by_name[c] for c in CLASSES])


def classes_of(ratios: np.ndarray, thresholds: tuple[float, float]) -> np.ndarray:
    """Class codes of speed ratios, as ``formats.traffic_data.classify_speed`` classes them."""
    names = np.where(ratios >= thresholds[0], "low",
                     np.where(ratios >= thresholds[1], "average", "heavy"))
    codes = np.empty(len(ratios), dtype=np.intp)
    for code, name in enumerate(CLASSES):
        codes[names == name] = code
    return codes


def with_classes(net: Network, codes: np.ndarray) -> Network:
    """``net`` with other traffic classes (and the travel times they give); ``net`` itself
    when they are its own."""
    if np.array_equal(codes, net.traffic):
        return net
    cls = np.ascontiguousarray(codes, dtype=net.traffic.dtype)
    time_h = np.ascontiguousarray(net.length_mi / SPEED_MPH[cls])
    for a in (cls, time_h):
        a.setflags(write=False)
    return replace(net, traffic=cls, time_h=time_h)


def pivot(shipped: np.ndarray, base: np.ndarray, sim: np.ndarray,
          free_kph: np.ndarray) -> np.ndarray:
    """The pivot-point speed ratios of a simulation (see the module docstring).

    Parameters
    ----------
    shipped
        Each segment's shipped speed ratio.
    base, sim
        The baseline's and this run's simulated speeds (km/h; ``simulate.UNUSED`` where no
        vehicle was on the segment).
    free_kph
        Free-flow speeds (km/h), the baseline of a segment the baseline did not use (NaN where
        unknown: the segment keeps its ratio).
    """
    used = sim > 0
    baseline = np.where(base > 0, base, free_kph)
    ok = used & np.isfinite(baseline) & (baseline > 0)
    factor = np.ones(len(shipped))
    factor[ok] = sim[ok] / baseline[ok]
    return np.clip(shipped * factor, *RATIO_CLIP)


@dataclass
class Callbacks:
    """What a front end hears as the study goes: ``step(level, iteration, what)`` before each
    piece of work (``what``: "routing", "simulating", and "done" when the level is finished;
    ``level`` is ``NOISE_LEVEL`` for the noise floor's run), ``note(line)`` for a line to
    show."""

    step: Callable[[float, int, str], None] = lambda level, k, what: None
    note: Callable[[str], None] = lambda line: None


@dataclass
class Study:
    """Everything the levels share: the network, scenario, trips and the draw."""

    net: Network
    net_path: Path
    scenario: Scenario
    options: AdoptionOptions
    period: str
    span: Bin
    thresholds: tuple[float, float]
    trips: list[Trip]
    others: list[Any]
    sumo: simulate.SumoNetwork
    draw: Draw
    origin: np.ndarray  # node index per trip (-1: cannot adopt)
    destination: np.ndarray
    eligible: np.ndarray
    shipped_ratio: np.ndarray
    free_kph: np.ndarray
    key: str

    def adopters(self, level: float) -> np.ndarray:
        """The indices of the trips that adopt at ``level``, in trip order."""
        return np.flatnonzero(self.draw.adopters(level, self.eligible))


def identity_key(net_sha: str, scenario: Scenario, options: AdoptionOptions, period: str
                 ) -> str:
    """What every checkpoint of the study depends on (not the levels: a level is computed
    from these alone), hashed."""
    doc = {"engine": ENGINE_VERSION, "network": net_sha, "scenario": scenario.digest,
           "fleet": options.fleet.key(), "seed": options.seed, "period": period,
           "prices": repr(options.prices)}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def prepare_study(net: Network, net_path: Path, scenario: Scenario, options: AdoptionOptions
                  ) -> Study:
    """Read the trips, match the SUMO network, make the draw and find which trips can adopt.

    Raises
    ------
    VpcroError
        For bad trips, a SUMO network that does not match the network, or no trip the network
        can route.
    """
    check_options(options)
    period = options.period or scenario.period
    span = period_bin(net, scenario, period)
    thresholds = thresholds_of(net, period)
    trips, others = read_trips(scenario)
    sumo = simulate.sumo_network(scenario.sumo_net, net)
    origin = np.full(len(trips), -1, dtype=np.int64)
    destination = np.full(len(trips), -1, dtype=np.int64)
    for i, t in enumerate(trips):
        ends = sumo.ends(t)
        if ends is not None and ends[0] != ends[1]:
            origin[i], destination[i] = ends
    # A trip adopts only where the network joins its ends.
    eligible = origin >= 0
    for origins, rows in _batches(origin, eligible):
        value = trees(net, origins, "time").value
        eligible[rows] &= np.isfinite(value[np.searchsorted(origins, origin[rows]),
                                            destination[rows]])
    if not eligible.any():
        raise VpcroError(f"{scenario.trips}: no trip runs between two nodes the network "
                         f"{net.source} joins (is the SUMO network built from it?)")
    free = np.array([float(net.segment_properties(s).get("free_flow_kph") or math.nan)
                     for s in range(net.n_segments)])
    shipped = representative_ratios(thresholds)[net.traffic]
    key = identity_key(file_sha256(net_path), scenario, options, period)
    return Study(net, net_path, scenario, options, period, span, thresholds, trips, others,
                 sumo, draw(len(trips), options.fleet, options.seed), origin, destination,
                 eligible, shipped, free, key)


def _batches(origin: np.ndarray, mask: np.ndarray):
    """Unique origins of the masked trips in batches, with the trips (indices) of each."""
    rows = np.flatnonzero(mask)
    unique = np.unique(origin[rows])
    for start in range(0, len(unique), ORIGINS_PER_BATCH):
        part = unique[start:start + ORIGINS_PER_BATCH]
        yield part, rows[np.isin(origin[rows], part)]


def route_trips(study: Study, net: Network, rows: np.ndarray, objective: str
                ) -> list[np.ndarray]:
    """Each of some trips' routes (segment arrays) on ``net``: the least-cost route for the
    trip's vehicle and SOC (``objective`` cost; where its vehicle cannot make the trip on its
    charge, the fastest) or the fastest (``time``)."""
    out: dict[int, np.ndarray] = {}
    mask = np.zeros(len(study.trips), dtype=bool)
    mask[rows] = True
    groups = [(None, mask)] if objective == "time" else [
        (e, mask & (study.draw.entry == i)) for i, e in enumerate(study.options.fleet.shares)]
    fallback = []
    for entry, m in groups:
        if not m.any():
            continue
        for origins, part in _batches(study.origin, m):
            if entry is None:
                found = trees(net, origins, "time")
            else:
                found = trees(net, origins, "cost", vehicle=entry.vehicle,
                              soc=DEFAULT_SOC if entry.soc is None else entry.soc,
                              prices=study.options.prices)
            row_of = {int(o): r for r, o in enumerate(origins)}
            for i in part:
                t = found.tree(row_of[int(study.origin[i])])
                d = int(study.destination[i])
                if t.reachable(d):
                    out[int(i)] = t.path(d)
                else:
                    fallback.append(int(i))
    if fallback:
        fastest = route_trips(study, net, np.array(fallback, dtype=np.int64), "time")
        out.update(zip(fallback, fastest))
    return [out[int(i)] for i in rows]


def price_trips(study: Study, net: Network, rows: np.ndarray, routes: Sequence[np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray]:
    """Money (USD) and time (h) of some trips' routes on ``net``, each priced for the trip's
    vehicle and SOC.

    Raises
    ------
    VpcroError
        When a price is not finite (a cost model out of range).
    """
    money = np.zeros(len(rows))
    hours = np.zeros(len(rows))
    entry = study.draw.entry[rows] if len(rows) else np.empty(0, dtype=np.int64)
    for e, share in enumerate(study.options.fleet.shares):
        idx = np.flatnonzero(entry == e)
        if not len(idx):
            continue
        priced = price_routes(net, [routes[i] for i in idx], share.vehicle,
                              soc=DEFAULT_SOC if share.soc is None else share.soc,
                              prices=study.options.prices)
        money[idx] = [r.cost_usd for r in priced]
        hours[idx] = [r.time_h for r in priced]
    if not (np.isfinite(money).all() and np.isfinite(hours).all()):
        raise VpcroError("a route's price is not finite (a cost model out of range)")
    return money, hours


def relative_gap(study: Study, net: Network, rows: np.ndarray, routes: Sequence[np.ndarray],
                 best: Sequence[np.ndarray]) -> float:
    """The relative gap of some adopters' routes on ``net``: their money on ``routes`` less
    on ``best`` (their least-cost routes there), over the first; 0 without adopters."""
    if not len(rows):
        return 0.0
    paid = math.fsum(price_trips(study, net, rows, routes)[0].tolist())
    least = math.fsum(price_trips(study, net, rows, best)[0].tolist())
    return max(0.0, (paid - least) / paid) if paid > 0 else 0.0


def swap_routes(study: Study, level: float, k: int, routes: Sequence[np.ndarray],
                best: Sequence[np.ndarray]) -> tuple[list[np.ndarray], int, int]:
    """Iteration ``k``'s route swap: a share ``1 / (k + 1)`` (rounded up) of the adopters whose
    least-cost route differs from their route move to it, drawn with a generator seeded by the
    study's seed, the level and ``k`` alone (the same whatever order the levels run in).

    Returns
    -------
    tuple of (list, int, int)
        The adopters' routes after the swap, how many had a different least-cost route and how
        many moved.
    """
    differ = np.array([i for i, (a, b) in enumerate(zip(routes, best))
                       if not np.array_equal(a, b)], dtype=np.int64)
    count = -(-len(differ) // (k + 1))
    rng = np.random.default_rng([study.options.seed, round(level * 1000), k])
    moving = differ[rng.choice(len(differ), size=count, replace=False)] if count else differ
    out = list(routes)
    for i in moving:
        out[int(i)] = best[int(i)]
    return out, len(differ), count


# --------------------------------------------------------------------------------------------
# Checkpoints


@dataclass
class Iteration:
    """A finished (level, iteration): the speed ratios after it, the adopters' routes on them,
    the residual, and what it took."""

    level: float
    iteration: int
    ratios: np.ndarray
    speeds: np.ndarray  # this iteration's simulated speeds (iteration 0: none, all UNUSED)
    routes: list[np.ndarray]  # per adopter, in trip order
    residual: float  # the relative gap (iteration 0: 1, nothing measured yet)
    via_routes: int
    seconds: dict[str, float]
    #: The share of the adopters whose least-cost route differed from their route, and the
    #: share that moved to it (iteration 0: every one).
    best_changed: float = 1.0
    moved: float = 1.0


def iteration_folder(out: Path, level: float, k: int) -> Path:
    return out / "levels" / level_name(level) / f"iter-{k}"


def _save(folder: Path, it: Iteration, key: str) -> None:
    starts = np.cumsum([0] + [len(r) for r in it.routes]).astype(np.int64)
    segs = (np.concatenate(it.routes) if it.routes else np.empty(0)).astype(np.int64)
    for name, a in (("ratios", it.ratios), ("speeds", it.speeds), ("route_segments", segs),
                    ("route_starts", starts)):
        np.save(folder / f"{name}.npy", np.ascontiguousarray(a), allow_pickle=False)
    doc = {"key": key, "level": it.level, "iteration": it.iteration, "adopters": len(it.routes),
           "residual": it.residual, "best_changed": it.best_changed, "moved": it.moved,
           "via_routes": it.via_routes, "seconds": it.seconds}
    (folder / "iteration.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def load_iteration(out: Path, level: float, k: int, key: str, n_segments: int
                   ) -> Iteration | None:
    """A checkpoint of this study, or None when it is missing, of another study or damaged."""
    folder = iteration_folder(out, level, k)
    try:
        doc = json.loads((folder / "iteration.json").read_text(encoding="utf-8"))
        if doc.get("key") != key or doc.get("iteration") != k:
            return None
        arrays = {n: np.load(folder / f"{n}.npy", allow_pickle=False)
                  for n in ("ratios", "speeds", "route_segments", "route_starts")}
    except (OSError, ValueError, AttributeError):
        return None
    if not {"residual", "best_changed", "moved", "seconds"} <= set(doc):
        return None
    starts, segs = arrays["route_starts"], arrays["route_segments"]
    if (arrays["ratios"].shape != (n_segments,) or arrays["speeds"].shape != (n_segments,)
            or len(starts) != doc.get("adopters", -1) + 1 or starts[-1] != len(segs)):
        return None
    routes = [segs[a:b] for a, b in zip(starts[:-1], starts[1:])]
    return Iteration(level, k, arrays["ratios"], arrays["speeds"], routes,
                     float(doc["residual"]), int(doc.get("via_routes", 0)),
                     {k_: float(v) for k_, v in doc["seconds"].items()},
                     float(doc["best_changed"]), float(doc["moved"]))


def simulate_demand(study: Study, work: Path, fixed: dict[int, tuple[list[str], bool]],
                    seed: int) -> tuple[np.ndarray, float]:
    """Simulate the scenario's trips (``fixed``: the adopters' SUMO routes) in the new folder
    ``work``, removed after: each segment's simulated speed and the seconds it took."""
    work.mkdir()
    t0 = time.perf_counter()
    simulate.write_routes(work / simulate.ROUTES_FILE, study.trips, study.others, fixed)
    edgedata = simulate.run_sumo(study.scenario, work, seed=seed)
    speeds = simulate.segment_speeds(edgedata, study.sumo, study.span)
    seconds = time.perf_counter() - t0
    shutil.rmtree(work)
    return speeds, seconds


@dataclass
class NoiseRun:
    """The noise floor's simulation: level 0's demand with SUMO seed ``seed``."""

    seed: int
    speeds: np.ndarray
    seconds: float


def noise_seed(seed: int) -> int:
    """The SUMO seed of the noise floor's run: the study's next one (its previous at the top
    of the range)."""
    return seed + 1 if seed + 1 < 2 ** 32 else seed - 1


def run_noise(out: Path, study: Study, callbacks: Callbacks) -> NoiseRun:
    """Run (or read back, from ``out/NOISE_FOLDER``) the noise floor's simulation."""
    folder = out / NOISE_FOLDER
    seed = noise_seed(study.options.seed)
    try:
        doc = json.loads((folder / "noise.json").read_text(encoding="utf-8"))
        speeds = np.load(folder / "speeds.npy", allow_pickle=False)
        if (doc.get("key") == study.key and doc.get("seed") == seed
                and speeds.shape == (study.net.n_segments,)):
            return NoiseRun(seed, speeds, float(doc["seconds"]))
    except (OSError, ValueError, AttributeError, KeyError, TypeError):
        pass
    callbacks.step(NOISE_LEVEL, 1, "simulating")
    kept: list[NoiseRun] = []

    def fill(tmp: Path) -> None:
        speeds, seconds = simulate_demand(study, tmp / "sumo", {}, seed)
        np.save(tmp / "speeds.npy", speeds, allow_pickle=False)
        (tmp / "noise.json").write_text(json.dumps(
            {"key": study.key, "seed": seed, "seconds": seconds}, indent=1) + "\n",
            encoding="utf-8")
        kept.append(NoiseRun(seed, speeds, seconds))

    write_folder(folder, fill, kind=CHECKPOINT_KIND)
    callbacks.step(NOISE_LEVEL, 1, "done")
    return kept[0]


def run_level(out: Path, study: Study, level: float, baseline: np.ndarray | None,
              callbacks: Callbacks) -> list[Iteration]:
    """Run (or read back) one level's iterations; the last is the level's result.

    ``baseline`` is level 0's simulated speeds (None when this is level 0, whose own run is the
    baseline).
    """
    opts = study.options
    n = study.net.n_segments
    rows = study.adopters(level)
    done: list[Iteration] = []

    def save(level_: float, k: int, compute: Callable[[Path], Iteration]) -> Iteration:
        target = iteration_folder(out, level_, k)
        target.parent.mkdir(parents=True, exist_ok=True)
        kept: list[Iteration] = []

        def fill(tmp: Path) -> None:
            it = compute(tmp)
            _save(tmp, it, study.key)
            kept.append(it)

        write_folder(target, fill, kind=CHECKPOINT_KIND)
        return kept[0]

    # Iteration 0: the adopters' routes on the shipped classes.
    it = load_iteration(out, level, 0, study.key, n)
    if it is None:
        callbacks.step(level, 0, "routing")

        def first(tmp: Path) -> Iteration:
            t0 = time.perf_counter()
            routes = route_trips(study, study.net, rows, "cost")
            return Iteration(level, 0, study.shipped_ratio.copy(), np.full(n, simulate.UNUSED),
                             routes, 1.0 if len(rows) else 0.0, 0,
                             {"simulation": 0.0, "routing": time.perf_counter() - t0})
        it = save(level, 0, first)
    done.append(it)
    for k in range(1, opts.max_iterations + 1):
        found = load_iteration(out, level, k, study.key, n)
        if found is None:
            prev = done[-1]

            def step(tmp: Path, prev: Iteration = prev, k: int = k) -> Iteration:
                callbacks.step(level, k, "simulating")
                work = tmp / "sumo"
                fixed = {}
                via = 0
                for i, path in zip(rows, prev.routes):
                    edges, whole = study.sumo.route_edges(study.trips[int(i)], path)
                    fixed[int(i)] = (edges, whole)
                    via += not whole
                speeds, sim_s = simulate_demand(study, work, fixed, opts.seed)
                base = speeds if baseline is None else baseline
                new = pivot(study.shipped_ratio, base, speeds, study.free_kph)
                ratios = prev.ratios + (new - prev.ratios) / k
                callbacks.step(level, k, "routing")
                t0 = time.perf_counter()
                net_k = with_classes(study.net, classes_of(ratios, study.thresholds))
                best = route_trips(study, net_k, rows, "cost")
                gap = relative_gap(study, net_k, rows, prev.routes, best)
                routes, differ, moved = swap_routes(study, level, k, prev.routes, best)
                n_rows = max(len(rows), 1)
                return Iteration(level, k, ratios, speeds, routes, gap, via,
                                 {"simulation": sim_s, "routing": time.perf_counter() - t0},
                                 differ / n_rows, moved / n_rows)
            found = save(level, k, step)
        done.append(found)
        if found.residual <= opts.tolerance:
            break
    callbacks.step(level, len(done) - 1, "done")
    return done


def default_jobs() -> int:
    """The levels run at once by default: two, or one on a one-CPU machine (a simulation is
    one process)."""
    return max(1, min(2, usable_cpus()))


def run_levels(net: Network, net_path: Path, scenario: Scenario, out: Path,
               options: AdoptionOptions, callbacks: Callbacks | None = None, *,
               jobs: int = 1) -> tuple[Study, dict[float, list[Iteration]], NoiseRun]:
    """Run (or read back) every level, level 0 (the baseline) first, and the noise floor.

    Parameters
    ----------
    net, net_path
        The network, loaded at the study's period, and its file (checked against the
        scenario's ``network_sha256`` by the caller: ``scenario.scenario_network``).
    scenario
        The SUMO scenario.
    out
        The output folder, already checked and made (``_io.open_output_folder``): the
        checkpoints go in its ``levels/``.
    options
        The study's options.
    callbacks
        Progress (from the pool's processes too, in the order their work goes).
    jobs
        Processes to run the levels in (1: one after another in this process). Level 0 and
        the noise floor run first, side by side, then the other levels; the results are the
        same whatever ``jobs``.

    Returns
    -------
    tuple of (Study, dict, NoiseRun)
        What the levels share, each level's iterations (the last is its result) and the noise
        floor's run, which ``summary.build_summary`` turns into the summary.
    """
    callbacks = callbacks or Callbacks()
    if not 1 <= jobs <= MAX_JOBS:
        raise VpcroError(f"--jobs must be 1 to {MAX_JOBS}, got {jobs}")
    study = prepare_study(net, net_path, scenario, options)
    levels = sorted({0.0, *options.levels})
    rest = [lv for lv in levels if lv != 0]
    if jobs > 1:
        _run_pooled(out, study, rest, jobs, callbacks)
    # Every level in order, read back from the pool's checkpoints (or computed here).
    results = {0.0: run_level(out, study, 0.0, None, callbacks)}
    noise = run_noise(out, study, callbacks)
    baseline = results[0.0][-1].speeds
    for level in rest:
        results[level] = run_level(out, study, level, baseline, callbacks)
    return study, results, noise


#: What a pool process works with (set by ``_start_worker`` in each process).
_WORKER: dict[str, Any] = {}


def _start_worker(out: Path, study: Study, queue: Any) -> None:
    _WORKER.update(out=out, study=study,
                   callbacks=Callbacks(step=lambda lv, k, what: queue.put((lv, k, what))))


def _level_task(level: float, baseline: np.ndarray | None) -> np.ndarray:
    its = run_level(_WORKER["out"], _WORKER["study"], level, baseline, _WORKER["callbacks"])
    return its[-1].speeds


def _noise_task() -> None:
    run_noise(_WORKER["out"], _WORKER["study"], _WORKER["callbacks"])


def _run_pooled(out: Path, study: Study, rest: list[float], jobs: int,
                callbacks: Callbacks) -> None:
    """Level 0 beside the noise floor, then the other levels, on ``jobs`` processes, each
    writing its checkpoints (whole, as ``run_level`` does); the processes and their SUMO runs
    end with this process."""
    context = multiprocessing.get_context(start_method())
    queue = context.Queue()

    def relay() -> None:
        # The processes' progress, heard here in the order it was said.
        while (said := queue.get()) is not None:
            callbacks.step(*said)

    workers = min(jobs, max(2, len(rest)))
    with WorkerPool(workers, context=context, initializer=_start_worker,
                    initargs=(out, study, queue), what="an adoption level") as pool:
        listener = threading.Thread(target=relay, name="vpcro-adoption-progress", daemon=True)
        listener.start()
        try:
            baseline = None
            first = {0.0: (_level_task, (0.0, None)), NOISE_LEVEL: (_noise_task, ())}
            for key, result in pool.as_completed(first):
                if key == 0.0:
                    baseline = result
            # The heaviest (most adopters to route) first, so that no process is left idle
            # with a long level still to start.
            later = {lv: (_level_task, (lv, baseline)) for lv in sorted(rest, reverse=True)}
            for _ in pool.as_completed(later):
                pass
        finally:
            queue.put(None)
            listener.join(timeout=5)
