"""A batch answered by several processes, in blocks answered out of order, reads exactly as one
process answering query by query; a worker that dies is a clean error."""

from __future__ import annotations

import csv
import io
import json
import os

import numpy as np
import pytest
from clirun import run_cli

import vpcro
from vpcro._processes import ordered_map
from vpcro.core import costs, point
from vpcro.core.batch import run_batch
from vpcro.core.costs import network_energy, segment_energy
from vpcro.core.pricing import price_route
from vpcro.formats import batch_output, batch_workers
from vpcro.formats.batch_output import csv_lines, jsonl_lines
from vpcro.formats.batch_workers import batch_text

VEHICLES = ("CV", "HEV", "BEV100", "PHEV20", "PHEV60")


@pytest.fixture(scope="module")
def porto():
    net = vpcro.load_network("porto")
    vpcro.prepare(net)  # its rank orders the blocks
    return net


def random_rows(net: vpcro.Network, count: int, seed: int = 0) -> list[dict[str, str]]:
    """Random queries, with some positions, bad ends, bad SOCs and ``all`` among them."""
    rng = np.random.default_rng(seed)
    ids = net.node_ids
    rows = []
    for k in range(count):
        o, d = (str(ids[i]) for i in rng.integers(net.n_nodes, size=2))
        if k % 11 == 3:  # a position, snapped when answered
            i = int(rng.integers(net.n_nodes))
            o = f"{net.lon[i] + 1e-5:.6f},{net.lat[i]:.6f}"
        rows.append({"origin": o, "destination": d,
                     "vehicle": VEHICLES[int(rng.integers(len(VEHICLES)))],
                     "soc": ("0.9", "0.4", "0.25", "")[int(rng.integers(4))],
                     "objective": "all" if k % 7 == 0 else "cost"})
    rows[5]["origin"] = "no-such-node"
    rows[9]["soc"] = "1.5"
    rows[12]["vehicle"] = "PHEV99"
    return rows


def one_by_one(net, rows, fmt: str) -> str:
    """The text of each row answered alone, in input order: what a batch must read as."""
    return "".join(batch_output.FORMATS[fmt](run_batch(net, rows)))


@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
@pytest.mark.parametrize("workers", [1, 2])
def test_a_batch_in_blocks_reads_as_its_queries_one_by_one(porto, monkeypatch, fmt, workers):
    monkeypatch.setattr(batch_workers, "BLOCK", 23)  # several blocks, the last one short
    rows = random_rows(porto, 120)
    expected = one_by_one(porto, rows, fmt)
    assert "".join(batch_text(porto, rows, fmt, workers=workers)) == expected
    if fmt == "jsonl":
        parsed = [json.loads(line) for line in expected.splitlines()]
        assert [p["origin"] for p in parsed] == [r["origin"] for r in rows]
        assert "error" in parsed[5] and "error" in parsed[9] and "error" in parsed[12]
        assert sum("error" in p for p in parsed) == 3
        assert all("routes" in p for k, p in enumerate(parsed) if k % 7 == 0 and "error" not in p)


def test_csv_text_has_one_header_and_a_line_a_query(porto, monkeypatch):
    monkeypatch.setattr(batch_workers, "BLOCK", 10)
    rows = random_rows(porto, 45, seed=3)
    text = "".join(batch_text(porto, rows, "csv", workers=2))
    read = list(csv.DictReader(io.StringIO(text)))
    assert len(read) == len(rows)
    assert [r["origin"] for r in read] == [r["origin"] for r in rows]
    assert text.count("origin,destination,vehicle") == 1


@pytest.mark.parametrize("nodes", [[12, 345, 6], ["a,b", 'say "c"', "d\ne"], "12 345 6", []])
def test_csv_lines_write_what_the_csv_module_writes(nodes):
    row = {"origin": '-8.61,41.15', "destination": 'x "y"', "vehicle": "CV", "soc": 0.4,
           "objective": "all", "nodes": nodes, "distance_mi": 1.25, "time_h": None,
           "feasible": True, "message": "a\nb", "savings": {"distance": {"saving_pct": 2.5}}}
    want = io.StringIO()
    writer = csv.DictWriter(want, fieldnames=batch_output.CSV_COLUMNS, extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    writer.writerow({**row, "saving_vs_distance_pct": 2.5,
                     "nodes": nodes if isinstance(nodes, str) else " ".join(map(str, nodes))})
    assert "".join(csv_lines([row])) == want.getvalue()


def test_an_empty_batch_is_only_a_header():
    net = vpcro.load_network("porto")
    assert "".join(batch_text(net, [], "csv")) == "".join(csv_lines([]))
    assert "".join(batch_text(net, [], "jsonl")) == "".join(jsonl_lines([])) == ""


def test_a_batch_has_one_snap_limit_checked_before_any_query(porto):
    with pytest.raises(vpcro.VpcroError, match="max_snap_m"):
        list(batch_text(porto, random_rows(porto, 20), "csv", max_snap_m=-1.0))


def test_a_big_batch_builds_the_hierarchy_first(library):
    net = vpcro.load_network("porto")
    eng = point.engine(net)
    eng.expect(10)  # ten trees cost less than ordering 2,820 nodes
    assert eng.hierarchy is None
    eng.expect(10_000)
    assert eng.hierarchy is not None


def _die(_: int) -> int:
    os._exit(3)


def _square(x: int) -> int:
    return x * x


def test_work_mapped_over_processes_comes_back_in_order():
    assert list(ordered_map(_square, range(25), 2)) == [x * x for x in range(25)]


def test_a_worker_that_dies_every_time_is_a_clean_error():
    with pytest.raises(vpcro.VpcroError, match="a batch worker process died .* times in a row"):
        list(ordered_map(_die, range(4), 2, what="a batch worker"))


@pytest.mark.parametrize("name", ["CV", "HEV", "BEV100"])
def test_fixed_cost_vehicles_are_priced_by_their_segments_energy(porto, library, name):
    vehicle = library[name]
    route = vpcro.route(porto, porto.node_ids[0], porto.node_ids[-1], vehicle)
    segs = route.segments
    kwh, gal = segment_energy(vehicle, porto.length_mi[segs], porto.traffic[segs])
    assert np.array_equal(route.segment_kwh, kwh) and np.array_equal(route.segment_gal, gal)
    p = route.prices
    # The totals are sums over the segments in driving order (not numpy's pairwise order).
    assert route.cost_usd == pytest.approx(float((p.electricity_usd_per_kwh * kwh
                                                  + p.gasoline_usd_per_gal * gal).sum()),
                                           rel=1e-13)


def test_segment_energy_is_kept_per_set_of_factors_and_bounded(porto, library, monkeypatch):
    cv = library["CV"]
    twin = vpcro.Vehicle("twin", cv.kind, cv.mi_per_gal, cv.mi_per_kwh)
    assert network_energy(porto, twin) is network_energy(porto, cv)
    one = sum(a.nbytes for a in network_energy(porto, cv))
    monkeypatch.setattr(costs, "MAX_KEPT_BYTES", 3 * one)
    others = [vpcro.Vehicle(f"v{k}", cv.kind, cv.mi_per_gal * (1 + k / 100), None)
              for k in range(6)]
    segments = vpcro.route(porto, porto.node_ids[0], porto.node_ids[9], cv).segments
    before = list(costs._KEPT[porto])
    for other in others:  # a route is priced on its own segments: nothing kept for it
        price_route(porto, segments, other)
    assert list(costs._KEPT[porto]) == before
    for other in others:
        network_energy(porto, other)
    held = costs._KEPT[porto]
    assert list(held) == [("energy", v.energy_key) for v in others[-3:]]  # the last three
    monkeypatch.setattr(costs, "MAX_KEPT_BYTES", 1)
    assert network_energy(porto, cv) is held[("energy", cv.energy_key)]  # the last, whatever
    assert len(held) == 1
    phev = library["PHEV20"]
    assert costs.plug_in_weights(porto, phev) is costs.plug_in_weights(porto, phev)
    assert not costs.plug_in_weights(porto, phev)[0].flags.writeable


def test_cli_batch_with_workers_writes_what_one_process_writes(tmp_path, capsys, porto,
                                                               monkeypatch):
    monkeypatch.setattr(batch_workers, "BLOCK", 40)
    queries = tmp_path / "queries.csv"
    rows = random_rows(porto, 150, seed=5)
    with open(queries, "w", newline="") as fh:
        out = csv.DictWriter(fh, fieldnames=list(rows[0]))
        out.writeheader()
        out.writerows(rows)
    texts = []
    for workers in ("1", "2"):
        target = tmp_path / f"out{workers}.csv"
        code, _, err = run_cli(capsys, "batch", "porto", str(queries), "--format", "csv",
                               "-o", str(target), "--workers", workers)
        assert code == 0, err
        texts.append(target.read_text())
    assert texts[0] == texts[1]
    assert len(list(csv.DictReader(io.StringIO(texts[0])))) == len(rows)
    code, _, err = run_cli(capsys, "batch", "porto", str(queries), "--workers", "0")
    assert code == 2 and "--workers" in err and "Traceback" not in err


@pytest.mark.parametrize("column", ["origin", "destination", "vehicle", "soc", "objective"])
def test_one_huge_field_is_its_rows_error_and_the_others_are_answered(tmp_path, capsys, porto,
                                                                      column):
    """A 200 kB field (over csv's 128 KiB field limit) refused the whole file without naming
    the row; now that row gets its error and every other row its answer."""
    rows = random_rows(porto, 120, seed=7)
    rows = [r for k, r in enumerate(rows) if k not in (5, 9, 12)]  # only answerable rows
    rows[60][column] = "9" * 200_000
    queries = tmp_path / "queries.csv"
    with open(queries, "w", newline="") as fh:
        out = csv.DictWriter(fh, fieldnames=list(rows[0]))
        out.writeheader()
        out.writerows(rows)
    code, text, err = run_cli(capsys, "batch", "porto", str(queries), "--workers", "1")
    assert code == 0, err
    results = [json.loads(line) for line in text.splitlines()]
    assert len(results) == len(rows)
    error = results[60]["error"]
    assert column in error and len(error) < 300, error  # which field, in one short line
    assert all("error" not in r for k, r in enumerate(results) if k != 60)
    # The csv module's own limit is the process's: it is as it was.
    assert csv.field_size_limit() == 131072


def test_a_row_without_an_objective_asks_what_route_gives_by_default(tmp_path, capsys, porto):
    """``vpcro route`` compared the three strategies by default, a batch row gave only the
    least-cost route: one default now, ``all``, said in both commands' help."""
    o, d = str(porto.node_ids[10]), str(porto.node_ids[2000])
    queries = tmp_path / "q.csv"
    queries.write_text(f"origin,destination,vehicle\n{o},{d},PHEV20\n")
    code, text, err = run_cli(capsys, "batch", "porto", str(queries), "--workers", "1")
    assert code == 0, err
    row = json.loads(text)
    code, text, err = run_cli(capsys, "route", "porto", "--from", o, "--to", d, "--vehicle",
                              "PHEV20", "--format", "json")
    assert code == 0, err
    alone = json.loads(text)
    assert row["objective"] == "all" and set(row["routes"]) == set(alone["routes"])
    assert row["savings"] == alone["savings"]
    for command in ("route", "batch"):
        code, text, _ = run_cli(capsys, command, "--help")
        flat = " ".join(text.split())
        assert "all (the default" in flat or "[default: all]" in flat
