"""Named traffic periods in the network format, ``--period NAME`` and ``traffic apply --as-period``."""

from __future__ import annotations

import copy
import json

import pytest
from clirun import run_cli as run

import vpcro
from vpcro import CLASSES, VpcroError
from vpcro.formats.geojson import network_from_geojson, traffic_periods

PERIODS = [{"name": "am-peak", "begin": "07:30", "end": "09:30", "description": "morning"},
           {"name": "pm-peak", "begin": "16:30", "end": "18:30"}]


def node(i, lon):
    return {"type": "Feature", "properties": {"id": i},
            "geometry": {"type": "Point", "coordinates": [lon, 60.17]}}


def segment(a, b, lon_a, lon_b, traffic, by_period=None):
    props = {"from": a, "to": b, "traffic": traffic, "length_m": 500.0, "oneway": False}
    if by_period is not None:
        props["traffic_by_period"] = by_period
    return {"type": "Feature", "properties": props,
            "geometry": {"type": "LineString", "coordinates": [[lon_a, 60.17], [lon_b, 60.17]]}}


def document():
    return {"type": "FeatureCollection",
            "metadata": {"name": "periods", "traffic": "made up",
                         "traffic_periods": copy.deepcopy(PERIODS)},
            "features": [node("a", 24.90), node("b", 24.91), node("c", 24.92),
                         segment("a", "b", 24.90, 24.91, "heavy",
                                 {"am-peak": "heavy", "pm-peak": "low"}),
                         # No pm-peak class: it keeps its traffic in that period.
                         segment("b", "c", 24.91, 24.92, "average", {"am-peak": "average"}),
                         segment("a", "c", 24.90, 24.92, "low")]}


def classes_of(net) -> dict[tuple[str, str], str]:
    return {(net.node_ids[int(net.tail[s])], net.node_ids[int(net.head[s])]):
            CLASSES[int(net.traffic[s])] for s in range(net.n_segments)}


@pytest.fixture
def net_file(tmp_path):
    path = tmp_path / "periods.geojson"
    path.write_text(json.dumps(document()))
    return path


def test_the_default_period_is_the_first_and_uses_traffic(net_file):
    net = vpcro.load_network(net_file)
    assert net.metadata["period"] == PERIODS[0]
    assert classes_of(net)[("a", "b")] == "heavy"
    assert classes_of(net) == classes_of(vpcro.load_network(net_file, period="am-peak"))


def test_a_period_takes_its_classes_and_a_segment_without_one_keeps_traffic(net_file):
    net = vpcro.load_network(net_file, period="pm-peak")
    got = classes_of(net)
    assert got[("a", "b")] == got[("b", "a")] == "low"
    assert got[("b", "c")] == "average"
    assert got[("a", "c")] == "low"
    assert net.metadata["period"]["name"] == "pm-peak"
    # The file's own metadata is not changed by loading.
    assert "period" not in json.loads(net_file.read_text())["metadata"]


def test_an_unknown_period_names_the_file_and_the_periods(net_file):
    with pytest.raises(VpcroError) as info:
        vpcro.load_network(net_file, period="night")
    assert str(info.value) == (f"{net_file}: no traffic period 'night' (periods: am-peak, "
                               f"pm-peak)")


def test_a_network_without_periods_takes_no_period():
    net = vpcro.load_network("example-grid")
    assert "period" not in net.metadata
    with pytest.raises(VpcroError, match="the network has no traffic periods"):
        vpcro.load_network("example-grid", period="am-peak")


def broken(change):
    doc = document()
    change(doc)
    return doc


def set_periods(value):
    return lambda doc: doc["metadata"].__setitem__("traffic_periods", value)


def set_by_period(k, value):
    return lambda doc: doc["features"][k]["properties"].__setitem__("traffic_by_period", value)


@pytest.mark.parametrize("change, message", [
    (set_periods([]), "metadata.traffic_periods must be a non-empty list"),
    (set_periods({"name": "x"}), "metadata.traffic_periods must be a non-empty list"),
    (set_periods(["am"]), r"traffic_periods\[0\] must be an object"),
    (set_periods([{**PERIODS[0], "name": "AM peak"}]), r"\[0\]\.name must be 1 to 40"),
    (set_periods([{**PERIODS[0], "name": "x" * 41}]), r"\[0\]\.name must be 1 to 40"),
    (set_periods([PERIODS[0], PERIODS[0]]), r"\[1\]\.name 'am-peak' is given twice"),
    (set_periods([{**PERIODS[0], "begin": "7h30"}]), r"\[0\]\.begin: time must be HH:MM"),
    (set_periods([{**PERIODS[0], "end": 930}]), r"\[0\]\.end must be a time HH:MM"),
    (set_periods([{**PERIODS[0], "end": "07:00"}]), r"end 07:00 must be after begin 07:30"),
    (set_periods([{**PERIODS[0], "colour": "red"}]), r"unknown field 'colour'"),
    (set_periods([{**PERIODS[0], "description": 3}]), r"description must be text"),
    (set_by_period(3, {"am-peak": "heavy", "night": "low"}),
     r"feature 3: properties.traffic_by_period names unknown period 'night' \(periods: "
     r"am-peak, pm-peak\)"),
    (set_by_period(3, {"am-peak": "heavy", "pm-peak": "jammed"}),
     r"feature 3: properties.traffic_by_period.pm-peak must be one of low, average, heavy"),
    (set_by_period(4, ["average"]), r"feature 4: properties.traffic_by_period must be an object"),
    (set_by_period(3, {"am-peak": "low"}),
     r"feature 3: properties.traffic_by_period.am-peak is low but properties.traffic"),
    (lambda doc: doc["metadata"].pop("traffic_periods"),
     r"feature 3: properties.traffic_by_period needs metadata.traffic_periods"),
])
def test_every_field_is_checked_in_one_line(change, message):
    with pytest.raises(VpcroError, match=message) as info:
        network_from_geojson(broken(change), source="net.geojson")
    assert str(info.value).startswith("net.geojson: ")
    assert "\n" not in str(info.value)


def test_traffic_periods_of_metadata():
    assert traffic_periods({}) == []
    assert traffic_periods({"traffic_periods": PERIODS}) == PERIODS



def test_route_batch_and_network_info_take_a_period(net_file, tmp_path, capsys):
    times = {}
    for period in ("am-peak", "pm-peak"):
        code, out, err = run(capsys, "route", net_file, "--from", "a", "--to", "b",
                             "--vehicle", "CV", "--objective", "distance", "--format", "json",
                             "--period", period)
        assert code == 0, err
        times[period] = json.loads(out)["time_h"]
    assert times["pm-peak"] < times["am-peak"]  # heavy in the morning, low in the evening

    code, out, err = run(capsys, "route", net_file, "--from", "a", "--to", "b", "--vehicle",
                         "CV", "--format", "geojson", "--period", "pm-peak")
    assert json.loads(out)["metadata"]["period"]["name"] == "pm-peak"

    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle,objective\na,b,CV,distance\n")
    code, out, err = run(capsys, "batch", net_file, queries, "--period", "pm-peak")
    assert code == 0, err
    assert json.loads(out)["time_h"] == pytest.approx(times["pm-peak"])

    code, out, err = run(capsys, "network", "info", net_file, "--period", "pm-peak")
    assert code == 0, err
    assert "  - am-peak (07:30-09:30): morning\n  * pm-peak (16:30-18:30)\n" in out
    code, out, _ = run(capsys, "network", "info", net_file, "--format", "json")
    assert json.loads(out)["metadata"]["period"]["name"] == "am-peak"

    code, _, err = run(capsys, "route", net_file, "--from", "a", "--to", "b", "--vehicle",
                       "CV", "--period", "night")
    assert code == 2 and "no traffic period 'night'" in err and err.count("\n") == 1


def test_study_and_serve_take_a_period(net_file, tmp_path, capsys):
    code, _, err = run(capsys, "study", net_file, "--vehicles", "CV", "--no-figures",
                       "--period", "pm-peak", "--out", tmp_path / "study")
    assert code == 0, err
    summary = json.loads((tmp_path / "study" / "summary.json").read_text())
    assert summary["network"]["period"]["name"] == "pm-peak"

    pytest.importorskip("fastapi")
    from vpcro.service.app import ServiceConfig, create_app

    config = ServiceConfig(network=str(net_file), period="pm-peak")
    # The period travels to the worker processes with the rest of the configuration.
    assert json.loads(config.to_env())["period"] == "pm-peak"
    engine = create_app(config).state.engine
    assert classes_of(engine.net)[("a", "b")] == "low"


def test_the_report_shows_the_period(net_file, tmp_path):
    from vpcro.study.report.document import _network_blocks

    net = vpcro.load_network(net_file, period="pm-peak")
    result = vpcro.run_study(net, vpcro.make_cases([vpcro.load_vehicles()["CV"]], [0.9], ()), keep_pairs=True)
    items = [item for block in _network_blocks(result, "periods")
             for item in getattr(block, "items", ())]
    assert "Traffic period: pm-peak, 16:30 to 18:30" in items


def apply(capsys, net, data, out, *args):
    return run(capsys, "traffic", "apply", net, data, "-o", out, *args)


def test_traffic_apply_as_period(tmp_path, capsys):
    data = tmp_path / "t.csv"
    data.write_text("from,to,traffic,begin,end\n"
                    "A1,A2,heavy,07:30,08:30\nA1,A2,low,17:00,18:00\n")
    grid = vpcro.load_network("example-grid")
    # Else the classes below could not tell the data's from the grid's own.
    assert classes_of(grid)[("A1", "A2")] != "heavy" and classes_of(grid)[("A2", "A3")] != "heavy"

    am = tmp_path / "am.geojson"
    code, _, err = apply(capsys, "example-grid", data, am, "--period", "07:30-09:30",
                         "--as-period", "am-peak", "--period-description", "morning")
    assert code == 0, err
    doc = json.loads(am.read_text())
    assert doc["metadata"]["traffic_periods"] == [
        {"name": "am-peak", "begin": "07:30", "end": "09:30", "description": "morning"}]
    # The first period is the default, whose classes traffic holds.
    assert classes_of(vpcro.load_network(am))[("A1", "A2")] == "heavy"

    both = tmp_path / "both.geojson"
    code, _, err = apply(capsys, am, data, both, "--period", "16:30-18:30",
                         "--as-period", "pm-peak")
    assert code == 0, err
    doc = json.loads(both.read_text())
    assert [p["name"] for p in doc["metadata"]["traffic_periods"]] == ["am-peak", "pm-peak"]
    a1a2 = [f["properties"] for f in doc["features"]
            if f["properties"].get("from") == "A1" and f["properties"].get("to") == "A2"]
    assert a1a2 and all(p["traffic"] == "heavy" for p in a1a2)  # still the default's
    assert all(p["traffic_by_period"] == {"am-peak": "heavy", "pm-peak": "low"} for p in a1a2)
    assert classes_of(vpcro.load_network(both, period="pm-peak"))[("A1", "A2")] == "low"
    pm = vpcro.load_network(both, period="pm-peak")
    assert pm.metadata["traffic"].startswith("from t.csv, 16:30-18:30")
    # Segments without data keep their class in the new period.
    others = {k: v for k, v in classes_of(pm).items() if k not in (("A1", "A2"), ("A2", "A1"))}
    assert others == {k: v for k, v in classes_of(grid).items() if k in others}

    # The same name again replaces the period where it stands, and all of its classes.
    again = tmp_path / "again.geojson"
    data2 = tmp_path / "t2.csv"
    data2.write_text("from,to,traffic\nA2,A3,heavy\n")
    code, _, err = apply(capsys, both, data2, again, "--period", "16:00-19:00",
                         "--as-period", "pm-peak")
    assert code == 0, err
    doc = json.loads(again.read_text())
    assert doc["metadata"]["traffic_periods"][1] == {"name": "pm-peak", "begin": "16:00",
                                                     "end": "19:00"}
    assert len(doc["metadata"]["traffic_periods"]) == 2
    pm = classes_of(vpcro.load_network(again, period="pm-peak"))
    assert pm[("A1", "A2")] == "heavy"  # the old pm-peak class is gone: it keeps traffic
    assert pm[("A2", "A3")] == "heavy"


def test_traffic_apply_without_as_period_is_as_before(tmp_path, capsys):
    data = tmp_path / "t.csv"
    data.write_text("from,to,traffic\nA1,A2,heavy\n")
    out = tmp_path / "o.geojson"
    code, _, err = apply(capsys, "example-grid", data, out)
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert "traffic_periods" not in doc["metadata"]
    assert not any("traffic_by_period" in f["properties"] for f in doc["features"])
    assert classes_of(vpcro.load_network(out))[("A1", "A2")] == "heavy"


@pytest.mark.parametrize("args, message", [
    (["--as-period", "am-peak"], "storing traffic as period am-peak needs its time"),
    (["--period", "07:00-09:00", "--as-period", "AM"], "a period's name must be 1 to 40"),
    (["--period-description", "x"], "--period-description goes with --as-period"),
])
def test_traffic_apply_as_period_errors(tmp_path, capsys, args, message):
    data = tmp_path / "t.csv"
    data.write_text("from,to,traffic\nA1,A2,heavy\n")
    out = tmp_path / "o.geojson"
    code, _, err = apply(capsys, "example-grid", data, out, *args)
    assert code == 2 and message in err and err.count("\n") == 1
    assert not out.exists()


def test_traffic_apply_without_as_period_sets_the_default_period(net_file, tmp_path, capsys):
    data = tmp_path / "t.csv"
    data.write_text("from,to,traffic\na,b,low\n")
    out = tmp_path / "o.geojson"
    code, _, err = apply(capsys, net_file, data, out)
    assert code == 0, err  # what is written loads: traffic and the default's entry agree
    ab = json.loads(out.read_text())["features"][3]["properties"]
    assert ab["traffic"] == "low"
    assert ab["traffic_by_period"] == {"am-peak": "low", "pm-peak": "low"}
    assert classes_of(vpcro.load_network(out))[("a", "b")] == "low"
