"""The ``vpcro`` command, run as a user runs it: a subprocess through its real entry point.

Every figure it prints is checked against the Python API on the same network, vehicle and state
of charge; every failure must be one line on stderr and a documented exit status (1: no route,
2: bad input).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import vpcro
from vpcro.cli import cli as cli_group
from vpcro.core.batch import QUERY_COLUMNS, RESULT_KEYS

ROUTE_KEYS = ("nodes", "distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal",
              "feasible")
SIX = ["CV", "HEV", "PHEV20", "PHEV40", "PHEV60", "BEV100"]


def _command() -> list[str]:
    """The installed ``vpcro`` script next to this interpreter (or on PATH), else the module."""
    exe = (shutil.which("vpcro", path=str(Path(sys.executable).parent))
           or shutil.which("vpcro"))
    return [exe] if exe else [sys.executable, "-m", "vpcro"]


VPCRO = _command()


GRID = vpcro.formats.geojson.shipped_network_path("example-grid")


def run(*args, cwd: Path | None = None, env_network: Path | None = GRID
        ) -> subprocess.CompletedProcess:
    """Run the CLI; where NETWORK is left out it routes on ``env_network`` (the example grid,
    whose node ids A1..H8 these tests use), or on the shipped default when None."""
    env = {**os.environ, "COLUMNS": "120", "NO_COLOR": "1"}
    env.pop(vpcro.formats.geojson.DEFAULT_NETWORK_ENV, None)
    if env_network is not None:
        env[vpcro.formats.geojson.DEFAULT_NETWORK_ENV] = str(env_network)
    return subprocess.run([*VPCRO, *map(str, args)], capture_output=True, text=True, timeout=60,
                          cwd=cwd, env=env)


def run_many(*argvs) -> list[subprocess.CompletedProcess]:
    """Run several independent commands at once (each is a fresh process)."""
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        return list(pool.map(lambda argv: run(*argv), argvs))


def ok_json(proc: subprocess.CompletedProcess):
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    return json.loads(proc.stdout)


def assert_one_line_error(proc: subprocess.CompletedProcess, code: int) -> str:
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and proc.stderr.endswith("\n"), proc.stderr
    assert lines[0].startswith("vpcro:")
    assert proc.stdout == ""
    return lines[0]


def figures(route: vpcro.Route) -> dict:
    d = route.to_dict(segments=False)
    return {k: d[k] for k in ROUTE_KEYS}


@pytest.fixture(scope="module")
def net() -> vpcro.Network:
    return vpcro.load_network(GRID)


# --- small networks on disk ---------------------------------------------------------------------

def _point(node_id, lon, lat):
    return {"type": "Feature", "geometry": {"type": "Point", "coordinates": [lon, lat]},
            "properties": {"id": node_id}}


def _line(frm, to, a, b, traffic, length_m, **props):
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [a, b]},
            "properties": {"from": frm, "to": to, "traffic": traffic, "length_m": length_m,
                           **props}}


P = {1: [121.40, 31.20], 2: [121.41, 31.20], 3: [121.42, 31.20], 4: [121.45, 31.25],
     5: [121.46, 31.25]}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """Integer ids 1-3 joined (1 <-> 2 two-way, 2 -> 3), and 4 -> 5 apart from them."""
    doc = {"type": "FeatureCollection", "metadata": {"name": "tiny test net", "licence": "CC0-1.0"},
           "features": [*(_point(i, *P[i]) for i in P),
                        _line(1, 2, P[1], P[2], "low", 1609.344, oneway=False, name="first"),
                        _line(2, 3, P[2], P[3], "heavy", 3218.688, name="second"),
                        _line(4, 5, P[4], P[5], "average", 1000.0)]}
    path = tmp_path_factory.mktemp("nets") / "tiny.geojson"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("files")
    out = {}

    def put(name, text):
        out[name] = folder / name
        out[name].write_text(text, encoding="utf-8")

    put("not-json.geojson", "{ this is not json")
    put("bad-feature.geojson", json.dumps({"type": "FeatureCollection", "features": [
        _point("a", 0.0, 0.0), _point("b", 0.01, 0.0),
        _line("a", "b", [0.0, 0.0], [0.01, 0.0], "low", -5)]}))
    put("bad-vehicles.toml", '[vehicles.X]\nkind = "conventional"\n'
                             'mi_per_gal = { low = 40.0, average = 30.0 }\n')
    put("no-vehicle-column.csv", "origin,destination,soc\nA1,H8,0.9\n")
    put("queries.csv", "origin,destination,vehicle\nA1,H8,CV\n")
    return out


# --- help --------------------------------------------------------------------------------------

def _command_paths(group=None, prefix=()):
    group = group or cli_group
    for name, cmd in group.commands.items():
        yield (*prefix, name)
        if hasattr(cmd, "commands"):
            yield from _command_paths(cmd, (*prefix, name))


def test_help_for_every_command():
    paths = list(_command_paths())
    assert {("route",), ("batch",), ("vehicles",), ("network",), ("network", "info")} <= set(paths)
    argvs = [["--help"], *([*p, "--help"] for p in paths), ["network", "info", "-h"]]
    procs = run_many(*argvs, ["--version"])
    version = procs.pop()
    assert version.returncode == 0 and vpcro.__version__ in version.stdout
    for argv, proc in zip(argvs, procs):
        assert proc.returncode == 0, (argv, proc.stderr)
        assert proc.stderr == "", argv
        assert proc.stdout.startswith("Usage: vpcro"), argv
        assert " ".join(a for a in argv if not a.startswith("-")) in proc.stdout.splitlines()[0]
    root = procs[0].stdout
    for name in ("route", "batch", "vehicles", "network"):
        assert name in root


# --- route -------------------------------------------------------------------------------------

def test_route_text_shows_the_three_strategies(net):
    proc = run("route", "--from", "A1", "--to", "H8", "--vehicle", "PHEV20", "--soc", "0.4")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    comparison = vpcro.compare(net, "A1", "H8", "PHEV20", soc=0.4)
    lines = proc.stdout.splitlines()
    assert "PHEV20" in lines[0] and "A1" in lines[0] and "H8" in lines[0]
    for key, label in (("distance", "shortest distance"), ("time", "shortest time"),
                       ("cost", "least cost")):
        r = comparison.routes[key]
        # the table row (the route's node list is the line "<label>: A1 ...")
        row = next(line for line in lines
                   if line.startswith(label) and not line.startswith(f"{label}:"))
        assert f"{r.distance_mi:.2f}" in row and f"{r.cost_usd:.4f}" in row
        assert f"{label}: {' '.join(r.nodes)}" in proc.stdout


@pytest.mark.parametrize("vehicle, soc", [("HEV", 0.2), ("PHEV20", 0.4)])
def test_route_json_equals_the_api(net, vehicle, soc):
    doc = ok_json(run("route", "--from", "A1", "--to", "H8", "--vehicle", vehicle, "--soc", soc,
                      "--objective", "cost", "--format", "json"))
    assert set(ROUTE_KEYS) <= set(doc)
    api = vpcro.route(net, "A1", "H8", vehicle, soc=soc)
    assert {k: doc[k] for k in ROUTE_KEYS} == figures(api)
    assert doc["objective"] == "cost" and doc["vehicle"] == vehicle and doc["soc"] == soc
    # the per-segment rows add up to the totals
    assert math.fsum(s["cost_usd"] for s in doc["segments"]) == pytest.approx(doc["cost_usd"])
    assert [s["from"] for s in doc["segments"]] == doc["nodes"][:-1]


def test_route_all_json_has_every_strategy_and_savings(net):
    doc = ok_json(run("route", "--from", "B2", "--to", "G7", "--vehicle", "PHEV40", "--soc", "0.35",
                      "--objective", "all", "--format", "json"))
    comparison = vpcro.compare(net, "B2", "G7", "PHEV40", soc=0.35)
    assert set(doc["routes"]) == {"distance", "time", "cost"}
    for key, r in comparison.routes.items():
        assert {k: doc["routes"][key][k] for k in ROUTE_KEYS} == figures(r)
        assert doc["routes"][key]["objective"] == key
    assert set(doc["savings"]) == {"distance", "time"}
    for key, saving in comparison.savings().items():
        assert doc["savings"][key] == pytest.approx(saving)
        assert doc["savings"][key]["saving_usd"] >= 0  # the least-cost route is never dearer
    assert doc["routes"]["distance"]["distance_mi"] <= doc["routes"]["cost"]["distance_mi"]
    assert doc["routes"]["time"]["time_h"] <= doc["routes"]["cost"]["time_h"]
    assert doc["prices"] == {"electricity_usd_per_kwh": 0.114, "gasoline_usd_per_gal": 2.75,
                             "toll_rate_usd_per_mi": 0.0}


def test_route_geojson(net):
    doc = ok_json(run("route", "--from", "A1", "--to", "F6", "--vehicle", "BEV100",
                      "--format", "geojson"))
    assert doc["type"] == "FeatureCollection"
    comparison = vpcro.compare(net, "A1", "F6", "BEV100", soc=0.9)
    assert [f["properties"]["objective"] for f in doc["features"]] == list(comparison.routes)
    a, f6 = net.node_index("A1"), net.node_index("F6")
    for feature, r in zip(doc["features"], comparison.routes.values()):
        assert feature["type"] == "Feature"
        assert feature["geometry"]["type"] == "LineString"
        coords = feature["geometry"]["coordinates"]
        assert len(coords) >= 2 and all(len(c) == 2 for c in coords)
        assert coords[0] == [net.lon[a], net.lat[a]] and coords[-1] == [net.lon[f6], net.lat[f6]]
        assert {k: feature["properties"][k] for k in ROUTE_KEYS} == figures(r)
    assert doc["metadata"]["name"] == net.metadata["name"]
    assert set(doc["savings"]) == {"distance", "time"}


def test_route_on_a_file_network_keeps_integer_ids(tiny):
    doc = ok_json(run("route", tiny, "--from", "1", "--to", "3", "--vehicle", "CV",
                      "--objective", "cost", "--format", "json"))
    assert doc["nodes"] == [1, 2, 3]
    assert doc["origin"] == 1 and doc["destination"] == 3
    assert doc["distance_mi"] == pytest.approx(3.0)
    # 1 mi low and 2 mi heavy at Table 2's 52.8 and 16.4 mi/gal, $2.75/gal
    assert doc["gasoline_gal"] == pytest.approx(1 / 52.8 + 2 / 16.4)
    assert doc["cost_usd"] == pytest.approx(2.75 * (1 / 52.8 + 2 / 16.4))
    assert [s.get("name") for s in doc["segments"]] == ["first", "second"]


def test_route_with_a_user_vehicle(tmp_path, net):
    vehicles = tmp_path / "mine.toml"
    vehicles.write_text('[vehicles.Guzzler]\nkind = "conventional"\n'
                        'mi_per_gal = { low = 20.0, average = 12.0, heavy = 6.0 }\n\n'
                        '[vehicles.LongRange]\nbase = "PHEV20"\ntarget_soc = 0.1\n',
                        encoding="utf-8")
    lib = vpcro.load_vehicles(vehicles)
    got = run_many(
        ["route", "--from", "A1", "--to", "H8", "--vehicle", "guzzler", "--objective", "cost",
         "--format", "json", "--vehicle-file", vehicles],
        ["route", "--from", "A1", "--to", "H8", "--vehicle", "LongRange", "--soc", "0.3",
         "--objective", "cost", "--format", "json", "--vehicle-file", vehicles])
    guzzler, long_range = map(ok_json, got)
    assert {k: guzzler[k] for k in ROUTE_KEYS} == figures(
        vpcro.route(net, "A1", "H8", "Guzzler", vehicles=lib))
    assert guzzler["vehicle"] == "Guzzler"
    # at SOC 0.3 the library PHEV20 has nothing usable; LongRange has 9.9 * 0.2 kWh
    assert long_range["usable_kwh"] == pytest.approx(9.9 * 0.2)
    assert long_range["electricity_kwh"] > 0
    assert {k: long_range[k] for k in ROUTE_KEYS} == figures(
        vpcro.route(net, "A1", "H8", "LongRange", soc=0.3, vehicles=lib))


def test_price_options(net):
    base = ["route", "--from", "A1", "--to", "H8", "--objective", "cost", "--format", "json"]
    cv, cv2, phev = map(ok_json, run_many(
        [*base, "--vehicle", "CV"],
        [*base, "--vehicle", "CV", "--gasoline-price", "5.5"],
        [*base, "--vehicle", "PHEV20", "--soc", "0.4", "--electricity-price", "0.2",
         "--gasoline-price", "4"]))
    assert {k: cv[k] for k in ROUTE_KEYS} == figures(vpcro.route(net, "A1", "H8", "CV"))
    assert cv2["nodes"] == cv["nodes"]
    assert cv2["cost_usd"] == pytest.approx(2 * cv["cost_usd"], rel=1e-12)
    assert cv2["gasoline_gal"] == cv["gasoline_gal"]
    prices = vpcro.Prices(0.2, 4.0)
    api = vpcro.route(net, "A1", "H8", "PHEV20", soc=0.4, prices=prices)
    assert {k: phev[k] for k in ROUTE_KEYS} == figures(api)
    assert phev["cost_usd"] == pytest.approx(0.2 * phev["electricity_kwh"]
                                             + 4 * phev["gasoline_gal"])


def test_battery_electric_beyond_its_charge_is_reported_infeasible(net):
    as_json, as_text = run_many(
        ["route", "--from", "A1", "--to", "H8", "--vehicle", "BEV100", "--soc", "0.31",
         "--objective", "cost", "--format", "json"],
        ["route", "--from", "A1", "--to", "H8", "--vehicle", "BEV100", "--soc", "0.31"])
    doc = ok_json(as_json)
    api = vpcro.route(net, "A1", "H8", "BEV100", soc=0.31)
    assert {k: doc[k] for k in ROUTE_KEYS} == figures(api)
    assert doc["feasible"] is False
    assert doc["usable_kwh"] == pytest.approx(54.0 * 0.01)
    assert doc["electricity_kwh"] > doc["usable_kwh"]
    assert f"{doc['electricity_kwh']:.3f} kWh" in doc["message"]
    assert "0.540 kWh usable" in doc["message"]
    assert as_text.returncode == 0 and as_text.stderr == ""
    assert as_text.stdout.count("NOT FEASIBLE") == 3
    assert f"{doc['electricity_kwh']:.3f} kWh" in as_text.stdout


def test_not_connected_exits_1(tiny):
    # 2 -> 3 is one-way, so 1 is out of reach from 3
    proc = run("route", tiny, "--from", "3", "--to", "1", "--vehicle", "CV")
    line = assert_one_line_error(proc, 1)
    assert "no route" in line and "3" in line and "1" in line


def test_a_position_beyond_the_snap_limit_is_refused(net):
    # 121.42,31.2 is 1.9 km west of A1 (121.44,31.2), the grid's south-west corner.
    default, wider, far_limit = run_many(
        ["route", "--from", "121.42,31.2", "--to", "H8", "--vehicle", "CV", "--format", "json"],
        ["route", "--from", "121.42,31.2", "--to", "H8", "--vehicle", "CV", "--format", "json",
         "--max-snap-m", "2500"],
        ["route", "--from", "A1", "--to", "121.42,31.2", "--vehicle", "CV", "--max-snap-m", "100"])
    line = assert_one_line_error(default, 2)
    assert "origin: 121.42,31.2 is 1906 m from the nearest node" in line
    assert "(at most 1000 m)" in line and "swapped" not in line
    assert wider.returncode == 0, wider.stderr
    assert wider.stderr.startswith("origin: snapped to node A1 (1906 m away)")
    doc = json.loads(wider.stdout)
    assert doc["routes"]["cost"]["nodes"] == vpcro.compare(net, "A1", "H8", "CV").routes[
        "cost"].nodes
    assert "destination:" in assert_one_line_error(far_limit, 2)


def test_a_position_given_lat_first_gets_a_hint():
    helsinki = run("route", "helsinki", "--from", "60.1643,24.9404", "--to", "24.9509,60.1699",
                   "--vehicle", "CV", env_network=None)
    grid = run("route", "--from", "31.2,121.44", "--to", "H8", "--vehicle", "CV")
    line = assert_one_line_error(helsinki, 2)
    assert "km from the nearest node" in line
    assert "did you mean 24.9404,60.1643 (lat,lon swapped)?" in line
    line = assert_one_line_error(grid, 2)
    assert "out of range" in line and "did you mean 121.44,31.2 (lat,lon swapped)?" in line


def test_output_file(tmp_path, net):
    out = tmp_path / "route.json"
    proc = run("route", "--from", "A1", "--to", "H8", "--vehicle", "CV", "--objective", "cost",
               "--format", "json", "-o", out)
    assert proc.returncode == 0 and proc.stdout == "" and proc.stderr == ""
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert {k: doc[k] for k in ROUTE_KEYS} == figures(vpcro.route(net, "A1", "H8", "CV"))
    assert sorted(os.listdir(tmp_path)) == ["route.json"]  # no temporary file left


def test_failed_route_does_not_create_the_output(tmp_path):
    out = tmp_path / "new.json"
    proc = run("route", "--from", "A1", "--to", "Z9", "--vehicle", "CV", "--format", "json",
               "-o", out)
    assert_one_line_error(proc, 2)
    assert os.listdir(tmp_path) == []


# --- errors ------------------------------------------------------------------------------------

R = ["route", "--from", "A1", "--to", "H8", "--vehicle", "CV"]
ERROR_CASES = {
    # name: (argv, what stderr must mention)
    "unknown node": (["route", "--from", "A1", "--to", "Z9", "--vehicle", "CV"], "'Z9'"),
    "odd digit node": (["route", "--from", "²", "--to", "H8", "--vehicle", "CV"], "unknown node"),
    "unknown vehicle": (["route", "--from", "A1", "--to", "H8", "--vehicle", "PHEV2"],
                        "did you mean 'PHEV20'"),
    "soc 1.5": ([*R, "--soc", "1.5"], "1.5"),
    "soc not a number": ([*R, "--soc", "half"], "--soc"),
    "missing network file": (["route", "/no/such/net.geojson", "--from", "A1", "--to", "H8",
                              "--vehicle", "CV"], "/no/such/net.geojson"),
    "network not json": (["route", "{not-json.geojson}", "--from", "a", "--to", "b",
                          "--vehicle", "CV"], "not valid JSON"),
    "network bad feature": (["route", "{bad-feature.geojson}", "--from", "a", "--to", "b",
                             "--vehicle", "CV"], "feature 2: properties.length_m"),
    "unknown option": ([*R, "--bogus"], "--bogus"),
    "unknown command": (["frobnicate"], "frobnicate"),
    "missing option": (["route", "--to", "H8", "--vehicle", "CV"], "--from"),
    "bad format": ([*R, "--format", "xml"], "xml"),
    "negative price": ([*R, "--gasoline-price", "-1"], "gasoline"),
    "bad vehicles file": ([*R, "--vehicle-file", "{bad-vehicles.toml}"], "mi_per_gal.heavy"),
    "batch missing vehicle column": (["batch", "{no-vehicle-column.csv}"], "'vehicle'"),
    "batch missing queries": (["batch", "/no/such/queries.csv"], "/no/such/queries.csv"),
    "batch too many paths": (["batch", "{queries.csv}", "{queries.csv}", "{queries.csv}"],
                             "at most"),
}


@pytest.fixture(scope="module")
def error_runs(files):
    def fill(arg):
        return str(files[arg[1:-1]]) if arg.startswith("{") and arg.endswith("}") else arg

    argvs = [[fill(a) for a in argv] for argv, _ in ERROR_CASES.values()]
    return dict(zip(ERROR_CASES, run_many(*argvs)))


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_bad_input_exits_2_with_one_line(error_runs, case):
    line = assert_one_line_error(error_runs[case], 2)
    assert ERROR_CASES[case][1] in line
    assert line.startswith("vpcro: error: ")


# --- batch -------------------------------------------------------------------------------------

QUERIES = [
    # origin, destination, vehicle, soc, objective, error expected
    ("A1", "H8", "PHEV20", "0.4", "cost", None),
    ("A1", "H8", "NOPE", "0.9", "cost", "unknown vehicle 'NOPE'"),
    ("H8", "A1", "CV", "", "", None),
    ("A1", "H8", "PHEV20", "abc", "", "soc"),
    ("A1", "ZZ", "CV", "0.9", "", "unknown node 'ZZ'"),
    ("B2", "G7", "BEV100", "0.31", "all", None),
    ("A1", "H8", "PHEV20", "1.5", "cost", "soc 1.5: a state of charge is a fraction"),
    ("C3", "F6", "phev40", "0.5", "time", None),
    ("A1", "H8", "CV", "0.9", "fastest", "unknown objective"),
    ("A1", "H8", "PHEV20", "0.4", "distance", None),
    ("H8", "H8", "HEV", "0.5", "cost", None),
]


def _write_queries(path: Path, rows=QUERIES, *, bom: bool = False) -> Path:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(QUERY_COLUMNS)
    writer.writerows(r[:5] for r in rows)
    path.write_text(("\ufeff" if bom else "") + buf.getvalue(), encoding="utf-8")
    return path


def _api(net, row):
    origin, destination, vehicle, soc, objective, _ = row
    soc = float(soc) if soc else 0.9
    objective = objective or "cost"
    if objective == "all":
        return vpcro.compare(net, origin, destination, vehicle, soc=soc)
    return vpcro.route(net, origin, destination, vehicle, soc=soc, objective=objective)


def test_batch_jsonl_one_result_per_row_in_order(tmp_path, net):
    queries = _write_queries(tmp_path / "q.csv")
    proc = run("batch", queries)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(results) == len(QUERIES)
    for row, result in zip(QUERIES, results):
        assert (result["origin"], result["destination"], result["vehicle"]) == row[:3]
        error = row[5]
        if error:
            assert error in result["error"]
            assert "\n" not in result["error"]
            assert "nodes" not in result
            continue
        assert "error" not in result
        api = _api(net, row)
        if isinstance(api, vpcro.Comparison):
            assert {k: result[k] for k in ROUTE_KEYS} == figures(api.routes["cost"])
            assert set(result["routes"]) == {"distance", "time", "cost"}
            for key, r in api.routes.items():
                assert {k: result["routes"][key][k] for k in ROUTE_KEYS} == figures(r)
            assert set(result["savings"]) == {"distance", "time"}
            for key, saving in api.savings().items():
                assert result["savings"][key] == pytest.approx(saving)
        else:
            assert {k: result[k] for k in ROUTE_KEYS} == figures(api)
            assert result["message"] == api.message
            assert result["switch_to_gasoline_mi"] == api.switch_to_gasoline_mi
    assert results[5]["feasible"] is False and "0.540 kWh" in results[5]["message"]
    assert results[10]["nodes"] == ["H8"] and results[10]["cost_usd"] == 0


def test_batch_csv_and_output_file(tmp_path, net):
    queries = _write_queries(tmp_path / "q.csv")
    out = tmp_path / "results.csv"
    to_file, to_stdout = run_many(["batch", queries, "--format", "csv", "-o", out],
                                  ["batch", queries, "--format", "csv"])
    assert to_file.returncode == 0 and to_file.stdout == "" and to_file.stderr == ""
    assert to_stdout.returncode == 0
    text = out.read_text(encoding="utf-8")
    assert text == to_stdout.stdout
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == len(QUERIES)
    header = text.splitlines()[0].split(",")
    assert header[:len(QUERY_COLUMNS) + len(RESULT_KEYS)] == [*QUERY_COLUMNS, *RESULT_KEYS]
    assert "error" in header
    for query, row in zip(QUERIES, rows):
        assert (row["origin"], row["destination"], row["vehicle"]) == query[:3]
        if query[5]:
            assert query[5] in row["error"] and row["nodes"] == ""
            continue
        assert row["error"] == ""
        api = _api(net, query)
        r = api.routes["cost"] if isinstance(api, vpcro.Comparison) else api
        assert row["nodes"] == " ".join(r.nodes)
        for key in ("distance_mi", "time_h", "cost_usd", "electricity_kwh", "gasoline_gal"):
            assert float(row[key]) == getattr(r, key)
        assert row["feasible"] == str(r.feasible)
    all_row = rows[5]
    api = _api(net, QUERIES[5])
    assert float(all_row["saving_vs_distance_pct"]) == pytest.approx(
        api.savings()["distance"]["saving_pct"])
    assert float(all_row["saving_vs_time_pct"]) == pytest.approx(
        api.savings()["time"]["saving_pct"])
    assert sorted(os.listdir(tmp_path)) == ["q.csv", "results.csv"]


def test_failed_batch_does_not_create_the_output(tmp_path):
    queries = _write_queries(tmp_path / "q.csv")
    old = tmp_path / "old.jsonl"
    old.write_text("previous results\n", encoding="utf-8")
    procs = run_many(
        ["batch", tmp_path / "missing.geojson", queries, "--format", "csv", "-o",
         tmp_path / "new.csv"],
        ["batch", tmp_path / "missing.geojson", queries, "-o", old])
    for proc in procs:
        assert "missing.geojson" in assert_one_line_error(proc, 2)
    assert sorted(os.listdir(tmp_path)) == ["old.jsonl", "q.csv"]
    assert old.read_text(encoding="utf-8") == "previous results\n"


def test_batch_on_a_file_network(tiny):
    queries = tiny.parent / "tiny-queries.csv"
    queries.write_text("vehicle,origin,destination\nCV,1,3\nCV,3,1\nCV,4,5\nCV,1,4\n",
                       encoding="utf-8")
    proc = run("batch", tiny, queries)
    assert proc.returncode == 0, proc.stderr
    results = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r.get("nodes") for r in results] == [[1, 2, 3], None, [4, 5], None]
    assert "no route" in results[1]["error"] and "no route" in results[3]["error"]


def test_batch_rows_take_positions_within_the_snap_limit(tmp_path, net):
    queries = tmp_path / "q.csv"
    queries.write_text('origin,destination,vehicle\n"121.44,31.2",H8,CV\n"121.42,31.2",H8,CV\n'
                       'A1,"31.2,121.44",CV\n', encoding="utf-8")
    default, wider = run_many(["batch", queries], ["batch", queries, "--max-snap-m", "2500"])
    assert default.returncode == 0 and default.stderr == "", default.stderr
    at_a1, too_far, swapped = [json.loads(line) for line in default.stdout.splitlines()]
    api = vpcro.route(net, "A1", "H8", "CV")
    assert at_a1["origin"] == "121.44,31.2" and at_a1["nodes"] == api.nodes
    assert {k: at_a1[k] for k in ROUTE_KEYS} == figures(api)
    assert "nodes" not in too_far
    assert too_far["error"].startswith("origin: 121.42,31.2 is 1906 m from the nearest node")
    assert "did you mean 121.44,31.2 (lat,lon swapped)?" in swapped["error"]
    assert swapped["error"].startswith("destination:")
    results = [json.loads(line) for line in wider.stdout.splitlines()]
    assert [r.get("nodes") for r in results[:2]] == [api.nodes, api.nodes]
    assert "error" in results[2]


def test_batch_accepts_a_utf8_bom(tmp_path, net):
    # spreadsheet programs often save "CSV UTF-8" with a byte-order mark before the header
    queries = _write_queries(tmp_path / "q.csv", QUERIES[:1], bom=True)
    proc = run("batch", queries)
    assert proc.returncode == 0, proc.stderr
    (result,) = [json.loads(line) for line in proc.stdout.splitlines()]
    assert {k: result[k] for k in ROUTE_KEYS} == figures(_api(net, QUERIES[0]))


def test_batch_with_only_a_header(tmp_path):
    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle\n", encoding="utf-8")
    as_csv = run("batch", queries, "--format", "csv")
    assert as_csv.returncode == 0 and as_csv.stdout.splitlines()[0].startswith("origin,")
    assert len(as_csv.stdout.splitlines()) == 1


# --- vehicles and network info -----------------------------------------------------------------

def test_vehicles_listing():
    as_json, as_text = run_many(["vehicles", "--format", "json"], ["vehicles"])
    listing = ok_json(as_json)
    assert [v["name"] for v in listing] == SIX
    lib = vpcro.load_vehicles()
    assert listing == [lib[name].to_dict() for name in SIX]
    assert as_text.returncode == 0 and as_text.stderr == ""
    for name in SIX:
        assert name in as_text.stdout
    assert "52.8/32.1/16.4" in as_text.stdout  # CV's Table 2 factors


def test_network_info(net, tiny):
    default, small_json = run_many(["network", "info"],
                                   ["network", "info", tiny, "--format", "json"])
    assert default.returncode == 0 and default.stderr == ""
    assert f"nodes: {net.n_nodes}, segments: {net.n_segments}" in default.stdout
    assert f"name: {net.metadata['name']}" in default.stdout
    assert str(GRID) in default.stdout
    info = ok_json(small_json)
    assert (info["nodes"], info["segments"]) == (5, 4)  # the two-way feature is two segments
    assert info["metadata"] == {"name": "tiny test net", "licence": "CC0-1.0"}
    assert info["file"] == str(tiny)
    # 1 mi low both ways, 2 mi heavy, 1000 m average
    road = 2 + 2 + 1000 / 1609.344
    assert info["road_mi"] == pytest.approx(road)
    assert info["traffic_share_by_distance"] == pytest.approx(
        {"low": 2 / road, "average": (1000 / 1609.344) / road, "heavy": 2 / road})


def test_the_default_network_is_porto_and_helsinki_is_a_name_away(monkeypatch):
    """With no NETWORK and no $VPCRO_NETWORK, commands use the shipped Porto network; the
    Helsinki city centre is still shipped, by name."""
    info = run("network", "info", env_network=None)
    assert info.returncode == 0, info.stderr
    assert "porto.geojson" in info.stdout and "nodes: 2820" in info.stdout
    assert "© OpenStreetMap contributors" in info.stdout and "ODbL" in info.stdout
    assert "SIMULATED, not measured" in info.stdout
    porto = vpcro.load_network("porto")
    monkeypatch.delenv(vpcro.formats.geojson.DEFAULT_NETWORK_ENV)
    assert vpcro.load_network().source == porto.source
    # Porto's Avenida dos Aliados to the airport, by position.
    proc = run("route", "--from", "-8.6110,41.1480", "--to", "-8.6780,41.2370", "--vehicle",
               "CV", "--format", "json", env_network=None)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    o = porto.node_ids[porto.nearest_node(-8.6110, 41.1480)[0]]
    d = porto.node_ids[porto.nearest_node(-8.6780, 41.2370)[0]]
    assert doc["routes"]["cost"]["nodes"] == vpcro.compare(porto, o, d, "CV").routes["cost"].nodes
    proc = run("route", "helsinki", "--from", "24.9404,60.1643", "--to", "24.9509,60.1699",
               "--vehicle", "CV", "--format", "json", env_network=None)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("snapped to node") == 2
    doc = json.loads(proc.stdout)
    city = vpcro.load_network("helsinki")
    o = city.node_ids[city.nearest_node(24.9404, 60.1643)[0]]
    d = city.node_ids[city.nearest_node(24.9509, 60.1699)[0]]
    api = vpcro.compare(city, o, d, "CV")
    for name, r in api.routes.items():
        assert doc["routes"][name]["nodes"] == r.nodes
        assert doc["routes"][name]["cost_usd"] == r.cost_usd
    assert doc["attribution"] == "© OpenStreetMap contributors"


def test_written_files_have_the_usual_mode(tmp_path):
    out = tmp_path / "r.json"
    run("route", "--from", "A1", "--to", "H8", "--vehicle", "CV", "--format", "json", "-o", out)
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask
