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
