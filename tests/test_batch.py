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


# --- money against time ------------------------------------------------------------------------

def write_queries(path, rows) -> None:
    with open(path, "w", newline="") as fh:
        out = csv.DictWriter(fh, fieldnames=list(rows[0]))
        out.writeheader()
        out.writerows(rows)


def porto_tolls(net) -> vpcro.Prices:
    """The prices ``vpcro batch`` routes at by default: the network's own toll rate."""
    return vpcro.Prices(toll_rate_usd_per_mi=net.toll_rate[0])


def tradeoff_rows(net) -> list[dict[str, str]]:
    ids = net.node_ids
    return [{"origin": str(ids[10]), "destination": str(ids[2000]), "vehicle": "PHEV20",
             "soc": "0.3", "objective": "cost", "value_of_time": ""},
            {"origin": str(ids[10]), "destination": str(ids[2000]), "vehicle": "CV",
             "soc": "", "objective": "all", "value_of_time": "25"},
            {"origin": str(ids[300]), "destination": str(ids[1500]), "vehicle": "HEV",
             "soc": "", "objective": "time", "value_of_time": "0"}]


def test_batch_rows_give_the_librarys_value_of_time_and_within_routes(porto):
    rows = tradeoff_rows(porto)
    results = list(run_batch(porto, [dict(r) for r in rows], value_of_time=10.0,
                             max_extra_minutes=3.0))
    for row, got, v in zip(rows, results, (10.0, 25.0, 0.0)):  # an empty cell: the flag's
        assert got["value_of_time"] == v and got["max_extra_minutes"] == 3.0
        soc = float(row["soc"] or 0.9)
        s = vpcro.pareto_routes(porto, row["origin"], row["destination"], row["vehicle"],
                                soc=soc)
        within = vpcro.cheapest_within(porto, row["origin"], row["destination"],
                                       row["vehicle"], soc=soc, extra_minutes=3.0)
        expected = {"within": within}
        if v:
            expected["value_of_time"] = vpcro.value_of_time_route(
                porto, row["origin"], row["destination"], row["vehicle"], soc=soc,
                value_of_time=v)
            assert expected["value_of_time"].cost_usd == s.for_value_of_time(v).cost_usd
        assert {"value_of_time", "within"} & set(got["routes"]) == set(expected)
        for key, r in expected.items():
            figures = got["routes"][key]
            assert (figures["cost_usd"], figures["time_h"], figures["nodes"]) == (
                r.cost_usd, r.time_h, r.nodes), key


def test_without_the_options_a_batch_makes_no_pareto_search(porto, monkeypatch):
    from vpcro.core import batch as core_batch

    def refused(*args, **kwargs):
        raise AssertionError("a Pareto search was made")

    monkeypatch.setattr(core_batch, "tradeoffs", refused)
    rows = random_rows(porto, 30, seed=3)
    for row in run_batch(porto, rows):
        assert "value_of_time" not in row and not {"value_of_time", "within"} & set(
            row.get("routes", {}))
    text = "".join(csv_lines(run_batch(porto, rows, nodes_text=True)))
    assert text.splitlines()[0] == ",".join(batch_output.CSV_COLUMNS)


def test_cli_batch_csv_has_prefixed_columns_and_rows_override_the_flag(tmp_path, capsys, porto):
    queries = tmp_path / "q.csv"
    rows = tradeoff_rows(porto)
    write_queries(queries, rows)
    code, text, err = run_cli(capsys, "batch", "porto", str(queries), "--format", "csv",
                              "--value-of-time", "10", "--max-extra-minutes", "3",
                              "--workers", "1")
    assert code == 0, err
    header = text.splitlines()[0].split(",")
    assert header[:len(batch_output.CSV_COLUMNS)] == list(batch_output.CSV_COLUMNS)
    assert header[len(batch_output.CSV_COLUMNS):] == list(
        batch_output.tradeoff_columns(True, True))
    assert "value_of_time_cost_usd" in header and "within_time_h" in header
    got = list(csv.DictReader(io.StringIO(text)))
    assert [g["value_of_time"] for g in got] == ["10.0", "25.0", "0.0"]
    assert got[2]["value_of_time_cost_usd"] == ""  # 0 $/h: the least-cost route is that one
    jsonl = [json.loads(line) for line in
             "".join(batch_output.jsonl_lines(run_batch(porto, [dict(r) for r in rows],
                                                        value_of_time=10.0,
                                                        max_extra_minutes=3.0,
                                                        nodes_text=True,
                                                        prices=porto_tolls(porto)))
             ).splitlines()]
    for g, j in zip(got, jsonl):
        for key in ("value_of_time", "within"):
            if key in j["routes"]:
                assert float(g[f"{key}_cost_usd"]) == j["routes"][key]["cost_usd"]
                assert g[f"{key}_nodes"] == j["routes"][key]["nodes"]
    # Only the rows' own values of time: the columns are there, the allowance's are not.
    code, text, err = run_cli(capsys, "batch", "porto", str(queries), "--format", "csv",
                              "--workers", "1")
    assert code == 0, err
    assert text.splitlines()[0].split(",")[len(batch_output.CSV_COLUMNS):] == list(
        batch_output.tradeoff_columns(True, False))


def test_cli_batch_with_workers_gives_the_tradeoffs_one_process_gives(tmp_path, capsys, porto,
                                                                      monkeypatch):
    monkeypatch.setattr(batch_workers, "BLOCK", 1)
    queries = tmp_path / "q.csv"
    write_queries(queries, tradeoff_rows(porto))
    texts = []
    for workers in ("1", "2"):
        code, text, err = run_cli(capsys, "batch", "porto", str(queries), "--format", "csv",
                                  "--value-of-time", "5", "--max-extra-minutes", "2",
                                  "--workers", workers)
        assert code == 0, err
        texts.append(text)
    assert texts[0] == texts[1]


@pytest.mark.parametrize("value", ["500", "-1", "nan", "inf", "fast", "1e999"])
def test_a_bad_value_of_time_in_a_row_is_the_files_error_naming_its_row(tmp_path, capsys,
                                                                         porto, value):
    queries = tmp_path / "q.csv"
    rows = tradeoff_rows(porto)
    rows[1]["value_of_time"] = value
    write_queries(queries, rows)
    out = tmp_path / "out.csv"
    code, _, err = run_cli(capsys, "batch", "porto", str(queries), "-o", str(out))
    assert code == 2 and "Traceback" not in err and not out.exists()
    line = err.strip().splitlines()[-1]
    assert "q.csv: row 3: value_of_time must be a number in [0, 200] $/h" in line, err


@pytest.mark.parametrize("option, value", [("--value-of-time", "201"),
                                           ("--value-of-time", "-5"),
                                           ("--max-extra-minutes", "601"),
                                           ("--max-extra-minutes", "x")])
def test_bad_tradeoff_options_are_one_line_errors(tmp_path, capsys, porto, option, value):
    queries = tmp_path / "q.csv"
    write_queries(queries, tradeoff_rows(porto))
    code, _, err = run_cli(capsys, "batch", "porto", str(queries), option, value)
    assert code == 2 and option in err and "Traceback" not in err
