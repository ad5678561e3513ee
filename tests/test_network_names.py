"""Shipped networks by name: ``vpcro.load_network("helsinki")`` and NETWORK in every command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from clirun import run_cli as run

import vpcro
from vpcro import VpcroError
from vpcro.formats.geojson import (
    resolve_network_path,
    shipped_network_path,
    shipped_networks,
)

DATA = Path(vpcro.__file__).parent / "data"



@pytest.fixture(autouse=True)
def no_env(monkeypatch, tmp_path):
    monkeypatch.delenv("VPCRO_NETWORK", raising=False)
    monkeypatch.chdir(tmp_path)  # no stray file named like a network in the way


def test_every_geojson_in_the_data_folder_is_a_shipped_network():
    assert set(shipped_networks()) == {p.stem for p in DATA.glob("*.geojson")}
    assert {"helsinki", "example-grid"} <= set(shipped_networks())


@pytest.mark.parametrize("name", ["helsinki", "example-grid"])
def test_load_network_by_name(name):
    net = vpcro.load_network(name)
    assert Path(net.source) == shipped_network_path(name)
    assert net.n_segments == vpcro.load_network(shipped_network_path(name)).n_segments


def test_a_file_wins_over_a_name(tmp_path):
    grid = shipped_network_path("example-grid").read_text()
    (tmp_path / "helsinki").write_text(grid)
    assert resolve_network_path("helsinki") == Path("helsinki")
    assert vpcro.load_network("helsinki").n_nodes == 64  # the grid, not Helsinki


def test_an_unknown_name_lists_the_shipped_ones_and_the_closest():
    with pytest.raises(VpcroError) as info:
        vpcro.load_network("helsnki")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("helsnki: no such network file")
    for name in shipped_networks():
        assert name in message
    assert message.endswith("did you mean helsinki?")


def test_a_missing_path_is_still_a_missing_file():
    with pytest.raises(VpcroError, match="nets/none.geojson: cannot read network file"):
        vpcro.load_network("nets/none.geojson")


def test_the_environment_variable_may_name_a_network(monkeypatch):
    monkeypatch.setenv("VPCRO_NETWORK", "example-grid")
    assert vpcro.load_network().n_nodes == 64


def test_commands_take_a_name(tmp_path, capsys):
    code, out, err = run(capsys, "network", "info", "example-grid", "--format", "json")
    assert code == 0, err
    assert json.loads(out)["nodes"] == 64

    code, out, err = run(capsys, "route", "example-grid", "--from", "A1", "--to", "H8",
                         "--vehicle", "CV", "--format", "json")
    assert code == 0, err
    assert json.loads(out)["routes"]["cost"]["nodes"][0] == "A1"

    queries = tmp_path / "q.csv"
    queries.write_text("origin,destination,vehicle\nA1,H8,CV\n")
    code, out, err = run(capsys, "batch", "example-grid", queries)
    assert code == 0, err
    assert "error" not in json.loads(out.splitlines()[0])

    data = tmp_path / "t.csv"
    data.write_text("from,to,traffic\nA1,A2,heavy\n")
    code, _, err = run(capsys, "traffic", "apply", "example-grid", data, "-o", tmp_path / "o.json")
    assert code == 0, err

    code, _, err = run(capsys, "study", "example-grid", "--origins", "2", "--vehicles", "CV",
                       "--no-figures", "--out", tmp_path / "study")
    assert code == 0, err
    summary = json.loads((tmp_path / "study" / "summary.json").read_text())
    assert summary["network"]["file"] == "example-grid.geojson"


def test_commands_refuse_an_unknown_name(capsys):
    code, _, err = run(capsys, "network", "info", "exampel-grid")
    assert code == 2
    assert err.count("\n") == 1 and "did you mean example-grid?" in err


def test_the_service_takes_a_name():
    pytest.importorskip("fastapi")
    from vpcro.service.app import ServiceConfig, create_app

    app = create_app(ServiceConfig(network="example-grid"))
    assert app.state.engine.net.n_nodes == 64
