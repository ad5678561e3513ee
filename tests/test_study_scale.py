"""The study at scale (``core.levels``, ``study.chunks``, ``study.stats``, ``study.dataset``)
specified as tests.

* ``Levels.sums`` is the sum along each node's path, walked up its predecessor chain one segment
  at a time, on small random networks with parallel segments and unreachable nodes.
* Sums merge exactly (``stats.fixed_sum``), so neither the chunking of the origins nor the
  number of worker processes changes the summary, the savings histograms or the dataset.
* The pairs dataset reads back in one line, with the layout its module docstring states.
"""

from __future__ import annotations

import dataclasses
import math
import random
from fractions import Fraction
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vpcro
from vpcro._errors import VpcroError
from vpcro.core.levels import Levels
from vpcro.core.network import build_network
from vpcro.core.search import trees, weight_trees
from vpcro.study import make_cases, pick_origins, run_study
from vpcro.study.chunks import chunk_origins, route_chunk
from vpcro.study.dataset import PairsWriter, dataset_bytes
from vpcro.study.output import StudyCallbacks, StudyOptions, run_and_write_study
from vpcro.study.run import StudyJob, run_studies, worker_pool
from vpcro.study.stats import FIXED_BITS, fixed_sum, from_fixed

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# ---------------------------------------------------------------------------------------------
# Levels.sums against a walk up the predecessor chain
# ---------------------------------------------------------------------------------------------

@st.composite
def forests(draw):
    """A random network of 2-8 nodes, some of them unreachable (no segment in, or none at
    all), with parallel segments (same tail and head, other lengths); origins in any order,
    repeats allowed; and positive weights per segment for a tree of its own."""
    n = draw(st.integers(2, 8))
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    chosen = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=14))
    # A parallel twin of some segments: the trees must take the lightest of them.
    chosen += draw(st.lists(st.sampled_from(chosen), max_size=4))
    m = len(chosen)
    lengths = draw(st.lists(st.floats(0.05, 4.0), min_size=m, max_size=m))
    classes = draw(st.lists(st.integers(0, 2), min_size=m, max_size=m))
    net = build_network([f"n{i}" for i in range(n)], np.linspace(0, 0.01, n), np.zeros(n),
                        tail=[u for u, _ in chosen], head=[v for _, v in chosen],
                        length_mi=lengths, traffic=classes)
    origins = np.array(draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n + 1)))
    # Weights on a coarse grid, so that parallel segments often tie (the first one wins).
    weights = np.array(draw(st.lists(st.sampled_from([0.5, 1.0, 1.5, 2.0]), min_size=m,
                                     max_size=m)))
    return net, origins, weights


def walk(net, pred_row: np.ndarray, origin: int, node: int) -> list[int] | None:
    """The segments from ``origin`` to ``node`` in path order, read off the predecessors one at
    a time; None where ``node`` is not reached."""
    if node == origin:
        return []
    path = []
    while node != origin:
        s = int(pred_row[node])
        if s < 0:
            return None
        path.append(s)
        node = int(net.tail[s])
        assert len(path) <= net.n_nodes, "a cycle in the predecessors"
    return path[::-1]


def check_levels(t) -> None:
    net, lv = t.net, t.levels
    k, n = t.pred.shape
    assert lv.shape == (k, n) and np.array_equal(lv.origins, t.origins)
    rng = np.random.default_rng(len(lv))
    per_segment = {w: rng.uniform(0.0, 3.0, size=(net.n_segments, w)) for w in (1, 2, 3, 5)}
    flat = rng.uniform(0.0, 3.0, size=net.n_segments)
    grids = {w: lv.to_grid(lv.segment_sums(v)) for w, v in per_segment.items()}
    flat_grid = lv.to_grid(lv.segment_sums(flat))
    # The same values given per position (the segment by which each node is reached).
    assert np.array_equal(lv.sums(flat[lv.seg]), lv.segment_sums(flat))
    depth = np.zeros((k, n), dtype=np.int64)
    reached = set()
    for r, o in enumerate(t.origins):
        for node in range(n):
            path = walk(net, t.pred[r], int(o), node)
            if path is None:
                assert math.isnan(flat_grid[r, node])
                for g in grids.values():
                    assert np.isnan(g[:, r, node]).all()
                continue
            depth[r, node] = len(path)
            if path:
                reached.add(r * n + node)
            # Summed from the origin on, as the levels do: the very same float64 additions.
            want = 0.0
            for s in path:
                want += flat[s]
            assert flat_grid[r, node] == want, (r, node, path)
            for w, v in per_segment.items():
                want = np.zeros(w)
                for s in path:
                    want = want + v[s]
                assert np.array_equal(grids[w][:, r, node], want), (w, r, node, path)
    # The positions are the reached non-origin cells, level by level, parents first.
    assert sorted(lv.flat.tolist()) == sorted(reached) and len(lv) == len(reached)
    assert lv.depth == (int(depth.max()) if len(lv) else 0)
    for i in range(lv.depth):
        a, b = int(lv.bounds[i]), int(lv.bounds[i + 1])
        rows, nodes = np.divmod(lv.flat[a:b], n)
        assert (depth[rows, nodes] == i + 1).all(), i
        parent = lv.parent[a:b]
        assert ((parent < a) | (parent == len(lv))).all()
        assert ((parent == len(lv)) == (i == 0)).all()
    assert np.array_equal(lv.seg, t.pred.reshape(-1)[lv.flat])


@SETTINGS
@given(case=forests())
def test_level_sums_equal_a_walk_up_the_predecessors(case):
    net, origins, weights = case
    for t in (trees(net, origins, "distance"), trees(net, origins, "time"),
              weight_trees(net, origins, weights, objective="weights")):
        check_levels(t)
    # Of parallel segments a tree takes the lightest, the first of equal ones.
    t = weight_trees(net, origins, weights, objective="weights")
    for r in range(len(origins)):
        for node in range(net.n_nodes):
            s = int(t.pred[r, node])
            if s < 0:
                continue
            twins = np.flatnonzero((net.tail == net.tail[s]) & (net.head == node))
            lightest = twins[weights[twins] == weights[twins].min()]
            assert s == lightest[0], (r, node, s, twins, weights[twins])


def test_levels_of_trees_that_reach_nothing():
    """Origins without a way out: no positions, depth 0, sums of nothing."""
    net = build_network(["a", "b", "c"], [0, 1, 2], [0, 0, 0], tail=[0], head=[1],
                        length_mi=[1.0], traffic=[0])
    t = trees(net, np.array([1, 2, 1]), "distance")
    lv = t.levels
    assert len(lv) == 0 and lv.depth == 0
    assert lv.sums(np.zeros((0, 4))).shape == (0, 4)
    grid = lv.to_grid(lv.segment_sums(np.ones(1)))
    assert grid[0, 1] == grid[1, 2] == grid[2, 1] == 0.0
    assert np.isnan(grid[0, [0, 2]]).all()
    assert isinstance(Levels.of(t.pred, net.tail, t.origins), Levels)


# ---------------------------------------------------------------------------------------------
# Exact sums: any split, any order
# ---------------------------------------------------------------------------------------------

values = st.lists(st.one_of(st.just(0.0), st.floats(2.0 ** -4, 1e6)), max_size=300)


@settings(max_examples=200, deadline=None)
@given(xs=values, cuts=st.lists(st.integers(0, 300), max_size=6), seed=st.integers(0, 2**32))
def test_fixed_sums_merge_exactly(xs, cuts, seed):
    x = np.array(xs, dtype=float)
    whole = fixed_sum(x)
    assert isinstance(whole, int)
    bounds = sorted({0, len(x), *(c for c in cuts if c <= len(x))})
    parts = [x[a:b] for a, b in pairwise(bounds)]
    assert sum(fixed_sum(p) for p in parts) == whole
    shuffled = x.copy()
    random.Random(seed).shuffle(shuffled)
    assert fixed_sum(shuffled) == whole
    assert math.isclose(from_fixed(whole), math.fsum(xs), rel_tol=1e-12, abs_tol=0.0)


def test_fixed_sum_of_many_values_across_blocks():
    """More values than one int64 partial sum takes (``stats._BLOCK``), split anywhere."""
    x = np.random.default_rng(5).uniform(0, 5e3, size=200_003)
    whole = fixed_sum(x)
    assert fixed_sum(x[:70_001]) + fixed_sum(x[70_001:]) == whole
    assert fixed_sum(x[::-1]) == whole
    assert math.isclose(from_fixed(whole), math.fsum(x.tolist()), rel_tol=1e-12, abs_tol=0.0)
    assert fixed_sum(np.zeros(0)) == 0 and from_fixed(0) == 0.0


def test_fixed_sum_is_exact_for_any_magnitude_and_sign():
    """Values from 2**-4 up are whole units already: the sum is their exact rational sum, also
    where a partial sum in floats would lose digits (values up to 1e300, both signs)."""
    rng = np.random.default_rng(8)
    x = rng.choice([-1.0, 1.0], size=40_000) * 2.0 ** rng.uniform(-4, 997, size=40_000)
    x[::7] = rng.uniform(2.0 ** -4, 1e3, size=len(x[::7]))  # small ones beside the huge
    exact = sum(Fraction(v) for v in x.tolist()) * 2 ** FIXED_BITS
    assert fixed_sum(x) == exact
    y = x[np.abs(x) < 1e30][:5_000].astype(np.float32)  # as the dataset's columns are
    assert fixed_sum(y) == sum(Fraction(float(v)) for v in y) * 2 ** FIXED_BITS
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(VpcroError, match="not a finite number"):
            fixed_sum(np.r_[x[:20_000], bad])


# ---------------------------------------------------------------------------------------------
# Chunks and workers change nothing
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def helsinki():
    return vpcro.load_network("helsinki")


@pytest.fixture(scope="module")
def cases(library):
    return make_cases([library[v] for v in ("CV", "HEV", "PHEV20", "BEV100")], [0.9, 0.3, 0.2],
                      ["PHEV20", "BEV100"])


def assert_same_study(a, b) -> None:
    assert a.summary.to_dict() == b.summary.to_dict()
    assert set(a.saving_counts) == set(b.saving_counts) == {"distance", "time"}
    for key in a.saving_counts:
        assert np.array_equal(a.saving_counts[key], b.saving_counts[key]), key
    assert a.reach == b.reach
    assert {k: (s.origin, s.destination) for k, s in a.samples.items()} == {
        k: (s.origin, s.destination) for k, s in b.samples.items()}


def test_chunking_does_not_change_the_study(helsinki, cases):
    origins = pick_origins(helsinki, 30, 4)
    seen = []
    many = run_study(helsinki, cases, origins=origins, seed=4, pairs_per_chunk=500,
                     keep_pairs=True, progress=lambda done, total: seen.append((done, total)))
    one = run_study(helsinki, cases, origins=origins, seed=4, pairs_per_chunk=10 ** 9,
                    keep_pairs=True)
    n_chunks = len(chunk_origins(origins, helsinki.n_nodes, 500))
    assert n_chunks >= 8 and len(many.chunks) == n_chunks and len(one.chunks) == 1
    assert seen == [(i, n_chunks) for i in range(n_chunks + 1)]
    assert np.array_equal(np.concatenate([c.origins for c in many.chunks]), origins)
    assert_same_study(many, one)
    # The pairs too, bit for bit.
    assert many.pairs.keys() == one.pairs.keys()
    for key, col in many.pairs.items():
        assert np.array_equal(col, one.pairs[key]), key
    # The sample exercises the tallies: changed routes, SOC changes, infeasible routes.
    s = one.summary
    assert s.vehicles["CV"][0.9].vs_shortest_distance.changed_pairs > 0
    assert s.soc_study["PHEV20"].changed_pct[0.2] > 0
    assert 0 < s.vehicles["BEV100"][0.3].infeasible_pct["cost"] <= 100
    assert "cv_hev" in one.samples


def test_a_chunk_in_parts_is_the_chunk(helsinki, cases, monkeypatch):
    """A chunk's pairs made part by part (an origin of a region has millions) are the chunk's,
    column by column, and a study tallied part by part is the same study."""
    from vpcro.study import run as study_run
    from vpcro.study.chunks import route_chunk_parts
    from vpcro.study.stats import Tally

    origins = pick_origins(helsinki, 3, 2)
    whole = route_chunk(helsinki, cases, origins, values_of_time=(0.0, 20.0))
    parts = list(route_chunk_parts(helsinki, cases, origins, values_of_time=(0.0, 20.0),
                                   pairs_per_part=37))
    assert len(parts) == -(-len(whole) // 37) > 5
    for name in ("origin", "destination"):
        assert np.array_equal(np.concatenate([getattr(p, name) for p in parts]),
                              getattr(whole, name))
    for key, col in whole.routes.items():
        assert np.array_equal(np.concatenate([p.routes[key] for p in parts]), col), key
    for i, cols in enumerate(whole.cases):
        assert all(p.tree_case == whole.tree_case for p in parts)
        for key, col in cols.items():
            assert np.array_equal(np.concatenate([p.cases[i][key] for p in parts]), col,
                                  equal_nan=col.dtype.kind == "f"), key
    merged = Tally.of(parts[0], cases)
    for p in parts[1:]:
        merged = merged.merge(Tally.of(p, cases))
    assert dataclasses.replace(merged, chunks=1).to_dict() == Tally.of(whole, cases).to_dict()
    # A study without a dataset is tallied so: the same study as with its chunks whole.
    alone = run_study(helsinki, cases, origins=origins, seed=2)
    monkeypatch.setattr(study_run, "PAIRS_PER_CHUNK", 37)
    in_parts = run_study(helsinki, cases, origins=origins, seed=2)
    assert_same_study(alone, in_parts)


def read_folder(folder):
    """A study folder's datasets: its parts' paths, and each dataset as one table."""
    import pyarrow.parquet as pq

    files = sorted(str(p.relative_to(folder)) for p in folder.rglob("*.parquet"))
    return files, {name: pq.read_table(folder / name) for name in ("routes", "cases")}


def test_workers_do_not_change_the_study_or_its_dataset(helsinki, cases, tmp_path):
    """Two spawned processes, each writing its chunks' parts, give what one process gives."""
    # Small chunks, so that there is work for both workers.
    origins = pick_origins(helsinki, 24, 2)
    runs = {}
    for workers in (1, 2):
        seen = []
        result = run_and_write_study(
            helsinki, cases, tmp_path / f"w{workers}", StudyOptions(
                origins=origins, seed=2, figures=False, pairs_per_chunk=800, workers=workers),
            callbacks=StudyCallbacks(routing=lambda d, t, seen=seen: seen.append((d, t)))
        ).result
        assert seen[-1] == (len(seen) - 1, len(seen) - 1) and len(seen) - 1 >= 4
        assert result.sink_seconds > 0
        runs[workers] = result
    assert_same_study(runs[1], runs[2])
    assert (tmp_path / "w1" / "summary.json").read_bytes() == \
        (tmp_path / "w2" / "summary.json").read_bytes()
    files1, tables1 = read_folder(tmp_path / "w1")
    files2, tables2 = read_folder(tmp_path / "w2")
    assert files1 == files2 and "routes/part-00003.parquet" in files1
    for name in tables1:
        assert tables1[name].num_rows > 0
        assert tables1[name].equals(tables2[name]), name


def test_periods_share_the_workers_and_give_their_own_studies(helsinki, cases, tmp_path):
    """A study and its compared periods in one pool of processes, which then draws the figures:
    each period's summary is that period's own study, and every figure is the one drawn here."""
    from vpcro.study import report

    traffic = np.roll(helsinki.traffic, 3)  # another traffic period
    traffic.flags.writeable = False
    off = dataclasses.replace(helsinki, traffic=traffic, _index={})
    main_origins, off_origins = pick_origins(helsinki, 20, 4), pick_origins(helsinki, 9, 5)
    seen = {"main": [], "off": []}
    done = run_and_write_study(
        helsinki, cases, tmp_path / "pooled", StudyOptions(
            origins=main_origins, seed=4, workers=2, pairs_per_chunk=600,
            periods={"off": (off, off_origins)}),
        callbacks=StudyCallbacks(routing=lambda d, t: seen["main"].append((d, t)),
                                 periods={"off": lambda d, t: seen["off"].append((d, t))}))
    result, written = done.result, done.files
    alone = run_study(helsinki, cases, origins=main_origins, seed=4)
    assert_same_study(result, alone)
    # The compared periods are studied without value-of-time levels.
    off_alone = run_study(off, cases, origins=off_origins, seed=4, samples=False,
                          values_of_time=())
    assert result.periods["off"].to_dict() == off_alone.summary.to_dict()
    assert result.periods["off"].to_dict() != result.summary.to_dict()
    for name, calls in seen.items():
        assert calls[0][0] == 0 and calls[-1][0] == calls[-1][1] >= 2, name
    # The figures the workers drew are those drawn in this process, byte for byte.
    here = report.write_figures(result, tmp_path / "here")
    assert set(here) == {k for k in written if k in (*report.FIGURES, report.LEVEL_FIGURE)}
    assert len(here) >= 5 and report.LEVEL_FIGURE in here
    for name, path in here.items():
        assert path.read_bytes() == written[name].read_bytes(), name


def test_several_jobs_in_one_queue_equal_each_run_alone(helsinki, cases):
    """``run_studies`` in this process: each job's result is that job's ``run_study``."""
    a = StudyJob(helsinki, cases, origins=pick_origins(helsinki, 6, 1), seed=1)
    b = StudyJob(helsinki, cases[:2], vpcro.Prices(gasoline_usd_per_gal=1.0),
                 origins=pick_origins(helsinki, 4, 2), seed=2, samples=False)
    with worker_pool(1, [a, b]) as pool:
        assert pool is None  # one worker: this process
        got = run_studies([a, b], pool=pool, pairs_per_chunk=500)
    assert_same_study(got[0], run_study(helsinki, cases, origins=a.origins, seed=1))
    assert got[1].summary.to_dict() == run_study(
        helsinki, cases[:2], prices=b.prices, origins=b.origins, seed=2,
        samples=False).summary.to_dict()
    assert not got[1].samples


# ---------------------------------------------------------------------------------------------
# The pairs dataset
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def written(helsinki, cases, tmp_path_factory):
    out = tmp_path_factory.mktemp("dataset") / "study"
    result = run_and_write_study(helsinki, cases, out, StudyOptions(
        origins=pick_origins(helsinki, 12, 9), seed=9, figures=False)).result
    return out, result


def test_dataset_reads_back_in_one_line(written, cases):
    import pandas as pd

    out, result = written
    df = pd.read_parquet(out / "cases")  # the one line of the dataset's docstring
    assert {"vehicle", "soc"} <= set(df.columns)
    got = df.groupby(["vehicle", "soc"], observed=True).size().to_dict()
    want = {(c.vehicle.name, str(c.soc)): result.summary.pairs for c in cases}
    assert {(str(v), str(s)): n for (v, s), n in got.items()} == want
    routes = pd.read_parquet(out / "routes")
    assert len(routes) == result.summary.pairs
    assert not routes.duplicated(["origin", "destination"]).any()
    joined = df.merge(routes, on=["origin", "destination"], how="left", validate="m:1",
                      indicator=True)
    assert (joined["_merge"] == "both").all()


def test_dataset_cost_routes_and_types(written):
    import pyarrow as pa
    import pyarrow.dataset as ds

    out, _ = written
    table = ds.dataset(out / "cases", format="parquet", partitioning="hive").to_table()
    routes = ds.dataset(out / "routes", format="parquet").to_table()
    for t in (table, routes):
        for field in t.schema:
            if pa.types.is_floating(field.type):
                assert field.type == pa.float32(), field
    assert pa.types.is_dictionary(table.schema.field("cost_route").type)
    cols = table.to_pydict()
    which = np.array(cols["cost_route"], dtype=object)
    assert set(which) == {"distance", "time", "own"}  # the sample has all three
    sums = [k for k in cols if k.startswith("cost_") and k not in (
        "cost_route", "cost_usd", "cost_kwh", "cost_gal", "cost_feasible")]
    assert sorted(sums) == sorted(f"cost_{n}" for n in (
        "mi", "h", "average_mi", "heavy_mi", "average_h", "heavy_h"))
    for name in sums:
        present = np.array([v is not None for v in cols[name]])
        assert np.array_equal(present, which == "own"), name
    usd = {s: np.array(cols[f"{s}_usd"], dtype=np.float32) for s in ("distance", "time", "cost")}
    assert np.array_equal(usd["cost"][which == "distance"], usd["distance"][which == "distance"])
    assert np.array_equal(usd["cost"][which == "time"], usd["time"][which == "time"])
    # Where the least-cost route is neither baseline's, it is its own: cheaper than both or
    # as cheap as one (a tie with another route).
    own = which == "own"
    assert (usd["cost"][own] <= np.minimum(usd["distance"], usd["time"])[own]).all()


def test_dataset_parts_are_whole(written, helsinki, cases, tmp_path, monkeypatch):
    out, _ = written
    names = [p.name for p in out.rglob("*")]
    assert not [n for n in names if ".tmp-" in n]
    assert dataset_bytes(out) == sum(p.stat().st_size for p in out.rglob("*.parquet")) > 0
    # One part per chunk in routes/ and in each case's folder.
    parts = sorted(p.name for p in (out / "routes").iterdir())
    for case_dir in (out / "cases").glob("*/*"):
        assert sorted(p.name for p in case_dir.iterdir()) == parts, case_dir
    # A part is renamed into place once written: interrupted before that, it is absent.
    chunk = route_chunk(helsinki, cases, np.array([0, 1]))
    writer = PairsWriter(tmp_path / "d", helsinki, cases)

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr("vpcro.study.dataset.os.replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        writer(0, chunk)
    assert not list((tmp_path / "d").rglob("*.parquet"))
    monkeypatch.undo()
    writer(0, chunk)  # written again, whole: the interrupted attempt's temporary file is gone
    d = tmp_path / "d"
    assert sorted(str(p.relative_to(d)) for p in d.rglob("*.parquet")) == sorted(
        ["routes/part-00000.parquet", *(f"cases/vehicle={c.vehicle.name}/soc={c.soc}/"
                                        f"part-00000.parquet" for c in cases)])
    assert not [p for p in d.rglob("*") if ".tmp-" in p.name]


def test_a_study_keeps_its_pairs_only_when_asked(library, tmp_path):
    """At scale the pairs go to the dataset chunk by chunk: a result without them cannot be
    written later, and says so in one line, writing nothing."""
    from vpcro.study import write_study

    net = build_network(["o", "a", "t"], [0, 0.01, 0.02], [0, 0, 0], tail=[0, 1, 0],
                        head=[1, 2, 2], length_mi=[1.0, 1.0, 2.5], traffic=[2, 2, 0])
    study = make_cases([library["CV"]], [0.9], [])
    lean = run_study(net, study)
    assert lean.chunks is None and lean.summary.pairs == 3
    with pytest.raises(vpcro.VpcroError, match="keep_pairs=True"):
        lean.pairs  # noqa: B018
    with pytest.raises(vpcro.VpcroError, match="keep_pairs=True"):
        write_study(lean, tmp_path / "study", figures=False)
    assert list(tmp_path.iterdir()) == []
    kept = run_study(net, study, keep_pairs=True)
    assert kept.summary.to_dict() == lean.summary.to_dict()
    assert len(kept.pairs["origin"]) == 3
    write_study(kept, tmp_path / "study", figures=False)
    assert (tmp_path / "study" / "routes" / "part-00000.parquet").exists()
