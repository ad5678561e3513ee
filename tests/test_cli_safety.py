"""The command never writes over what it reads, and its help and flags read the same everywhere."""

from __future__ import annotations

import json
import shutil

import pytest
from clirun import one_line_error

import vpcro
from vpcro import cli

GRID = vpcro.formats.geojson.shipped_network_path("example-grid")


def invoke(args, capsys) -> tuple[int, str, str]:
    """Run ``vpcro ARGS`` in this process: (exit status, stdout, stderr)."""
    try:
        cli.main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    got = capsys.readouterr()
    return code, got.out, got.err


@pytest.fixture
def grid(tmp_path):
    path = tmp_path / "grid.geojson"
    shutil.copyfile(GRID, path)
    return path


def test_route_output_that_is_its_network_is_refused(grid, capsys, tmp_path):
    before = grid.read_bytes()
    code, _, err = invoke(["route", grid, "--from", "A1", "--to", "H8", "--vehicle", "CV",
                           "--format", "json", "-o", grid], capsys)
    one_line_error(code, err, "is also an input")
    assert grid.read_bytes() == before
    link = tmp_path / "same.geojson"
    link.hardlink_to(grid)
    code, _, err = invoke(["route", grid, "--from", "A1", "--to", "H8", "--vehicle", "CV",
                           "-o", link], capsys)
    one_line_error(code, err, "is also an input")
    assert grid.read_bytes() == before


def test_batch_output_that_is_its_queries_or_vehicles_is_refused(grid, capsys, tmp_path):
    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle\nA1,H8,CV\n")
    mine = tmp_path / "mine.toml"
    mine.write_text('[vehicles.MINE]\nbase = "CV"\n')
    for output in (queries, mine, grid):
        before = output.read_bytes()
        code, _, err = invoke(["batch", grid, queries, "--vehicle-file", mine, "-o", output],
                              capsys)
        one_line_error(code, err, "is also an input")
        assert output.read_bytes() == before
    code, _, err = invoke(["batch", grid, queries, "-o", tmp_path / "out.jsonl"], capsys)
    assert code == 0, err
    assert (tmp_path / "out.jsonl").read_text().count("\n") == 1


def test_traffic_apply_output_that_is_an_input_is_refused(grid, capsys, tmp_path):
    data = tmp_path / "speeds.csv"
    data.write_text("from,to,traffic\nA1,A2,heavy\n")
    for output in (grid, data):
        before = output.read_bytes()
        code, _, err = invoke(["traffic", "apply", grid, data, "-o", output], capsys)
        one_line_error(code, err, "is also an input")
        assert output.read_bytes() == before


def test_import_osm_output_that_is_its_extract_is_refused(capsys, tmp_path):
    extract = tmp_path / "city.osm"
    extract.write_text("<osm version='0.6'></osm>\n")
    code, _, err = invoke(["network", "import-osm", extract, "-o", extract], capsys)
    one_line_error(code, err, "is also an input")
    assert extract.read_text() == "<osm version='0.6'></osm>\n"


def test_the_vehicle_file_flag_has_one_spelling_and_the_old_one_says_so(grid, capsys,
                                                                        tmp_path):
    """``--vehicles`` names vehicles in ``study``; elsewhere it was an old name of the file,
    now refused in one line that gives the spelling to use."""
    mine = tmp_path / "mine.toml"
    mine.write_text('[vehicles.MINE]\nbase = "HEV"\ndescription = "my car"\n')
    code, out, err = invoke(["route", grid, "--from", "A1", "--to", "H8", "--vehicle", "MINE",
                             "--format", "json", "--vehicle-file", mine], capsys)
    assert code == 0 and '"vehicle": "MINE"' in out, err
    code, out, err = invoke(["vehicles", "--vehicle-file", mine], capsys)
    assert code == 0 and "MINE" in out, err
    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle\nA1,H8,MINE\n")
    for command in (["route", grid, "--from", "A1", "--to", "H8", "--vehicle", "MINE"],
                    ["batch", grid, queries], ["vehicles"], ["serve", grid],
                    ["obd", "calibrate", queries, "--base", "MINE", "-o", tmp_path / "o.toml"]):
        code, out, err = invoke([*command, "--vehicles", mine], capsys)
        name = " ".join(str(c) for c in command[:2 if command[0] == "obd" else 1])
        one_line_error(code, err, f"--vehicles is not an option of `vpcro {name}`: give the "
                                  f"vehicle file as --vehicle-file {mine}")
        assert "--help" not in out
    assert "--vehicles" not in invoke(["route", "--help"], capsys)[1]


def test_help_gives_each_command_its_whole_summary(capsys):
    code, out, _ = invoke(["--help"], capsys)
    assert code == 0
    commands = out.split("Commands:")[1]
    assert "..." not in commands
    for name in ("batch", "network", "obd", "route", "serve", "study", "traffic", "vehicles"):
        assert f"  {name} " in commands
    assert "origin,destination,vehicle[,soc][,objective])" in commands


def test_network_info_says_how_each_length_counts_two_way_roads(capsys):
    code, out, _ = invoke(["network", "info"], capsys)
    assert code == 0
    assert "a two-way road counted once; segments: " in out and "each direction counted" in out
    assert "\nbbox: null" not in out and "provenance:" in out


def test_an_output_name_too_long_for_the_file_system_is_one_line(grid, capsys, tmp_path):
    """Every command that writes a file or a folder refuses, before any work, a name the file
    system cannot hold (its own or vpcro's temporary name beside it)."""
    queries = tmp_path / "queries.csv"
    queries.write_text("origin,destination,vehicle\nA1,H8,CV\n")
    log = tmp_path / "drive.csv"
    log.write_text("t_s,speed_mph,fuel_gph\n0,10,0.1\n")
    extract = tmp_path / "city.osm"
    extract.write_text("<osm version='0.6'></osm>\n")
    data = tmp_path / "speeds.csv"
    data.write_text("from,to,traffic\nA1,A2,heavy\n")
    for length in (256, 240):  # too long for any name; too long with vpcro's temporary name
        long = tmp_path / ("x" * length)
        for args in (["study", grid, "--vehicles", "CV", "--no-figures", "--out", long],
                     ["batch", grid, queries, "-o", long],
                     ["route", grid, "--from", "A1", "--to", "H8", "--vehicle", "CV", "-o", long],
                     ["network", "import-osm", extract, "-o", long],
                     ["traffic", "apply", grid, data, "-o", long],
                     ["obd", "calibrate", log, "--base", "CV", "-o", long]):
            code, _, err = invoke(args, capsys)
            one_line_error(code, err, f"is {length} bytes long")
            assert "give a shorter name" in err, args
        assert sorted(p.name for p in tmp_path.iterdir()) == [
            "city.osm", "drive.csv", "grid.geojson", "queries.csv", "speeds.csv"]


def test_a_state_of_charge_is_written_and_shown_as_people_write_it(grid, capsys, tmp_path):
    """The page showed SOC in percent, the command line took a fraction: now ``--soc``,
    ``--socs`` and a batch row take ``0.4`` or ``40%``, refuse ``40`` naming both spellings,
    and printed lines say "SOC 40%"."""
    route = ["route", grid, "--from", "A1", "--to", "H8", "--vehicle", "PHEV20"]
    code, fraction, err = invoke([*route, "--soc", "0.4", "--format", "json"], capsys)
    assert code == 0, err
    code, percent, err = invoke([*route, "--soc", "40%", "--format", "json"], capsys)
    assert code == 0, err
    assert percent == fraction and '"soc": 0.4' in percent  # JSON keeps the fraction
    code, text, err = invoke([*route, "--soc", "40%"], capsys)
    assert code == 0 and "SOC 40% (" in text and "SOC 0.4" not in text, err
    for bad, hint in (("40", "; for 40 percent, write 40%"), ("140%", ""), ("-0.1", ""),
                      ("half", "")):
        code, _, err = invoke([*route, "--soc", bad], capsys)
        one_line_error(code, err, f"--soc {bad if bad != 'half' else repr(bad)}: ")
        assert "a fraction from 0 to 1 (0.9) or a percentage (90%)" in err and hint in err
    code, _, err = invoke(["study", grid, "--socs", "90,60", "--out", tmp_path / "s"], capsys)
    one_line_error(code, err, "--socs 90: a state of charge is a fraction from 0 to 1 (0.9) or a "
                              "percentage (90%); for 90 percent, write 90%")
    assert not (tmp_path / "s").exists()
    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle,soc\nA1,H8,PHEV20,40%\nA1,H8,PHEV20,0.4\n"
                       "A1,H8,PHEV20,40\n")
    code, out, err = invoke(["batch", grid, queries], capsys)
    assert code == 0, err
    rows = [json.loads(line) for line in out.splitlines()]
    assert rows[0] == rows[1] and rows[0]["soc"] == 0.4
    assert "for 40 percent, write 40%" in rows[2]["error"]
    for command, option in (("route", "--soc"), ("study", "--socs")):
        code, text, _ = invoke([command, "--help"], capsys)
        flat = " ".join(text.split())
        assert "a percentage (90%) or a fraction (0.9)" in flat, (command, flat)
    code, text, _ = invoke(["vehicles"], capsys)
    assert "30%" in text  # the target SOC, as people read it
