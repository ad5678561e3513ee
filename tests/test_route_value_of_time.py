"""``vpcro route --value-of-time / --max-extra-minutes / --pareto``: the money-against-time
routes of ``core.pareto`` in the route command's table and JSON."""

from __future__ import annotations

import json
import re

import pytest
from clirun import run_cli

import vpcro

GRID = vpcro.formats.geojson.shipped_network_path("example-grid")
TRIP = ("--from", "A1", "--to", "H8", "--vehicle", "PHEV20")


@pytest.fixture(scope="module")
def net():
    return vpcro.load_network(GRID)


@pytest.fixture(scope="module")
def front(net):
    """The whole Pareto set of the trip, as the library gives it."""
    return vpcro.pareto_routes(net, "A1", "H8", "PHEV20", max_routes=None)


def route_json(capsys, *options) -> dict:
    code, out, err = run_cli(capsys, "route", GRID, *TRIP, "--format", "json", *options)
    assert code == 0, err
    return json.loads(out)


def route_text(capsys, *options) -> str:
    code, out, err = run_cli(capsys, "route", GRID, *TRIP, *options)
    assert code == 0, err
    return out


def table_row(text: str, label: str) -> list[str]:
    """The cells of the table's row whose strategy is ``label``."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.split("│")]
        if cells[0] == label:
            return cells
    raise AssertionError(f"no row {label!r} in:\n{text}")


@pytest.mark.parametrize("v", [2.0, 20.0, 200.0])
def test_the_value_of_time_row_is_the_least_generalized_cost_of_the_pareto_set(capsys, front, v):
    doc = route_json(capsys, "--value-of-time", v)
    r = doc["routes"]["value_of_time"]
    assert doc["value_of_time_usd_per_h"] == v
    best = min(p.cost_usd + v * p.time_h for p in front.routes)
    assert r["cost_usd"] + v * r["time_h"] == pytest.approx(best, rel=1e-12)
    exact = vpcro.value_of_time_route(vpcro.load_network(GRID), "A1", "H8", "PHEV20",
                                      value_of_time=v)
    assert r["nodes"] == exact.nodes
    row = table_row(route_text(capsys, "--value-of-time", v), f"value of time ${v:g}/h")
    assert row[1:4] == [f"{r['distance_mi']:.2f}", f"{60 * r['time_h']:.1f}",
                        f"{r['cost_usd']:.4f}"]


def test_a_value_of_time_trades_money_for_time_on_this_trip(capsys, front):
    # The trip's least-cost route is not its fastest: at $20/h the row leaves the least cost.
    doc = route_json(capsys, "--value-of-time", 20)
    assert doc["routes"]["value_of_time"]["time_h"] < doc["routes"]["cost"]["time_h"]
    assert doc["routes"]["value_of_time"]["cost_usd"] > doc["routes"]["cost"]["cost_usd"]


@pytest.mark.parametrize("x", [0.0, 0.5, 2.0, 5.0, 600.0])
def test_the_within_row_is_the_cheapest_route_within_the_allowance(capsys, front, x):
    doc = route_json(capsys, "--max-extra-minutes", x)
    r = doc["routes"]["within"]
    assert doc["max_extra_minutes"] == x
    limit_h = front.fastest.time_h + x / 60
    assert r["time_h"] <= limit_h * (1 + 1e-9)
    within = [p for p in front.routes if p.time_h <= limit_h * (1 + 1e-9)]
    assert r["cost_usd"] == pytest.approx(min(p.cost_usd for p in within), rel=1e-12)
    assert not any(p.cost_usd < r["cost_usd"] * (1 - 1e-9) for p in within)
    row = table_row(route_text(capsys, "--max-extra-minutes", x), f"within {x:g} min")
    assert row[2:4] == [f"{60 * r['time_h']:.1f}", f"{r['cost_usd']:.4f}"]


def test_pareto_lines_are_the_library_s_set(capsys, net):
    text = route_text(capsys, "--pareto")
    s = vpcro.pareto_routes(net, "A1", "H8", "PHEV20")
    lines = text.splitlines()
    at = next(k for k, line in enumerate(lines) if line.startswith("Pareto set"))
    assert f"({len(s.routes)} routes)" in lines[at]
    shown = lines[at + 1:at + 1 + len(s.routes)]
    pattern = re.compile(r"^\s+([\d.]+) min  \$([\d.]+)  \+([\d.]+) min, -\$([\d.]+)"
                         r"(?:  \((.*)\))?$")
    for k, (line, r) in enumerate(zip(shown, s.routes)):
        m = pattern.match(line)
        assert m, line
        assert m.group(1) == f"{60 * r.time_h:.1f}" and m.group(2) == f"{r.cost_usd:.4f}"
        assert m.group(3) == f"{60 * (r.time_h - s.fastest.time_h):.1f}"
        assert m.group(4) == f"{s.fastest.cost_usd - r.cost_usd:.4f}"
        marks = {"cheapest"} if k == 0 else {"fastest"} if k == len(s.routes) - 1 else set()
        assert set(filter(None, (m.group(5) or "").split(", "))) == marks
    # After the table, before the route lists.
    assert text.index("\nleast cost  ") < text.index("Pareto set") < text.index("least cost: ")


def test_pareto_json_carries_the_set(capsys, net):
    doc = route_json(capsys, "--pareto")
    s = vpcro.pareto_routes(net, "A1", "H8", "PHEV20")
    assert [(p["cost_usd"], p["time_h"], p["nodes"]) for p in doc["pareto"]] == \
        [(r.cost_usd, r.time_h, r.nodes) for r in s.routes]
    assert doc["pareto"][0]["cheapest"] and doc["pareto"][-1]["fastest"]
    assert doc["pareto"][0]["saving_usd"] == pytest.approx(s.fastest.cost_usd - s.cheapest.cost_usd)
    assert doc["pareto_size"] == s.size and doc["pareto_truncated"] is False
    # The least-cost strategy's route is the set's cheapest.
    assert doc["pareto"][0]["cost_usd"] == pytest.approx(doc["routes"]["cost"]["cost_usd"])


def test_all_three_together_and_with_one_objective(capsys):
    doc = route_json(capsys, "--objective", "cost", "--value-of-time", 10,
                     "--max-extra-minutes", 1, "--pareto")
    assert doc["objective"] == "cost"
    assert set(doc["routes"]) == {"value_of_time", "within"}
    assert len(doc["pareto"]) >= 2


def test_by_default_nothing_is_added(capsys):
    doc = route_json(capsys)
    assert set(doc["routes"]) == {"distance", "time", "cost"}
    assert "pareto" not in doc and "value_of_time_usd_per_h" not in doc
    text = route_text(capsys, "--value-of-time", 0)
    assert "value of time" not in text and "Pareto set" not in text and "within" not in text


@pytest.mark.parametrize("option, value", [
    ("--value-of-time", "200.5"), ("--value-of-time", "-1"), ("--value-of-time", "nan"),
    ("--value-of-time", "inf"), ("--value-of-time", "ten"),
    ("--max-extra-minutes", "-0.5"), ("--max-extra-minutes", "601"),
    ("--max-extra-minutes", "nan"), ("--max-extra-minutes", "five"),
])
def test_bad_values_get_one_line_errors(capsys, option, value):
    code, out, err = run_cli(capsys, "route", GRID, *TRIP, option, value)
    assert code == 2 and out == ""
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert option in err


def test_geojson_refuses_the_options_in_one_line(capsys):
    code, out, err = run_cli(capsys, "route", GRID, *TRIP, "--format", "geojson", "--pareto")
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert "--pareto" in err


def test_on_helsinki_from_positions_the_set_is_that_of_the_snapped_nodes(capsys):
    code, out, err = run_cli(capsys, "route", "helsinki", "--from", "24.9404,60.1643",
                             "--to", "24.9509,60.1699", "--vehicle", "PHEV20", "--soc", "31%",
                             "--format", "json", "--pareto", "--value-of-time", 30)
    assert code == 0, err
    doc = json.loads(out)
    s = vpcro.pareto_routes(vpcro.load_network("helsinki"), 25291550, 25469824, "PHEV20",
                            soc=0.31)
    assert [p["nodes"] for p in doc["pareto"]] == [r.nodes for r in s.routes]
    r = doc["routes"]["value_of_time"]
    assert r["cost_usd"] + 30 * r["time_h"] == pytest.approx(
        min(p.cost_usd + 30 * p.time_h for p in s.routes), rel=1e-12)
