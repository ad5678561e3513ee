"""The command never writes over what it reads, and its help and flags read the same everywhere."""

from __future__ import annotations

import shutil

import pytest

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


def one_line_error(code: int, err: str, needle: str) -> None:
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vpcro: error:"), err
    assert needle in lines[0], lines[0]
    assert "Traceback" not in err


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


def test_the_vehicle_file_flag_is_one_spelling_with_the_old_one_kept(grid, capsys, tmp_path):
    mine = tmp_path / "mine.toml"
    mine.write_text('[vehicles.MINE]\nbase = "HEV"\ndescription = "my car"\n')
    outs = []
    for flag in ("--vehicle-file", "--vehicles"):
        code, out, err = invoke(["route", grid, "--from", "A1", "--to", "H8", "--vehicle",
                                 "MINE", "--format", "json", flag, mine], capsys)
        assert code == 0, err
        outs.append(out)
    assert outs[0] == outs[1] and '"vehicle": "MINE"' in outs[0]
    code, out, err = invoke(["vehicles", "--vehicle-file", mine], capsys)
    assert code == 0 and "MINE" in out, err


def test_help_gives_each_command_its_whole_summary(capsys):
    code, out, _ = invoke(["--help"], capsys)
    assert code == 0
    commands = out.split("Commands:")[1]
    assert "..." not in commands
    for name in ("batch", "network", "obd", "route", "serve", "study", "traffic", "vehicles"):
        assert f"  {name} " in commands
    assert "origin,destination,vehicle[,soc][,objective])" in commands


def test_network_info_says_each_direction_is_counted(capsys):
    code, out, _ = invoke(["network", "info"], capsys)
    assert code == 0
    assert "each direction of a two-way road counted" in out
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
