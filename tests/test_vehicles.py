"""The vehicle library (Tables 1-3 of the paper, as restated in model.md), user vehicle files,
prices and state-of-charge checks."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import vpcro
from vpcro import Prices, VpcroError, load_vehicles
from vpcro.core.traffic import CLASSES
from vpcro.core.vehicles import check_soc

# model.md, Tables 1-2: battery kWh, mu_CS (mi/gal) and mu_CD (mi/kWh) for HWFET / UDDS / NYC,
# which are the low / average / heavy traffic classes.
TABLE_2 = {
    "CV": ("conventional", None, (52.8, 32.1, 16.4), None),
    "HEV": ("hybrid", 1.3, (59.7, 69.5, 48.0), None),
    "PHEV20": ("plug-in hybrid", 9.9, (58.6, 69.4, 45.7), (5.7, 6.2, 4.2)),
    "PHEV40": ("plug-in hybrid", 19.9, (58.2, 68.0, 43.1), (5.7, 6.0, 4.1)),
    "PHEV60": ("plug-in hybrid", 30.2, (57.8, 65.8, 40.3), (5.6, 5.7, 3.8)),
    "BEV100": ("battery electric", 54.0, None, (4.8, 5.2, 3.1)),
}
# model.md, Table 1: engine kW, motor kW, mass kg
TABLE_1 = {
    "CV": (110, None, 1371), "HEV": (73, 60, 1424), "PHEV20": (73, 78, 1569),
    "PHEV40": (73, 88, 1793), "PHEV60": (73, 98, 2027), "BEV100": (None, 120, 2265),
}
# model.md, Table 3: usable energy at SOC 0.9 with the target SOC 0.3
TABLE_3 = {"PHEV20": 5.94, "PHEV40": 11.94, "PHEV60": 18.12}


@pytest.fixture(scope="module")
def lib() -> vpcro.VehicleLibrary:
    return load_vehicles()


def write(tmp_path: Path, text: str, name: str = "my-vehicles.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def rejected(path: Path, *parts: str) -> str:
    """Load ``path`` expecting one VpcroError line naming the file and then ``parts`` in order."""
    pattern = ".*".join([re.escape(str(path)), *(re.escape(p) for p in parts)])
    with pytest.raises(VpcroError, match=pattern) as info:
        load_vehicles(path)
    message = str(info.value)
    assert "\n" not in message
    return message


# --- the shipped library -------------------------------------------------------------------------

def test_library_has_exactly_the_six_vehicles(lib):
    assert list(lib) == list(TABLE_2)
    assert len(lib) == 6


@pytest.mark.parametrize("name", list(TABLE_2))
def test_table_2_factors(lib, name):
    kind, battery, mpg, mpk = TABLE_2[name]
    v = lib[name]
    assert v.name == name
    assert v.kind == kind
    assert v.battery_kwh == (battery or 0.0)
    if mpg is None:
        assert v.mi_per_gal is None
    else:
        assert tuple(v.mi_per_gal) == mpg
    if mpk is None:
        assert v.mi_per_kwh is None
    else:
        assert tuple(v.mi_per_kwh) == mpk
    assert v.target_soc == 0.30
    assert v.uses_battery == (kind in ("plug-in hybrid", "battery electric"))


@pytest.mark.parametrize("name", list(TABLE_1))
def test_table_1_specs(lib, name):
    engine, motor, mass = TABLE_1[name]
    specs = lib[name].specs
    assert specs.get("engine_kw") == engine
    assert specs.get("motor_kw") == motor
    assert specs.get("mass_kg") == mass


def test_factors_are_read_only(lib):
    with pytest.raises(ValueError):
        lib["CV"].mi_per_gal[0] = 1.0


def test_to_dict_uses_the_file_field_names(lib):
    d = lib["PHEV20"].to_dict()
    assert d["mi_per_gal"] == dict(zip(CLASSES, TABLE_2["PHEV20"][2]))
    assert d["mi_per_kwh"] == dict(zip(CLASSES, TABLE_2["PHEV20"][3]))
    assert d["battery_kwh"] == 9.9 and d["target_soc"] == 0.3 and d["kind"] == "plug-in hybrid"
    assert "mi_per_kwh" not in lib["CV"].to_dict()
    assert "mi_per_gal" not in lib["BEV100"].to_dict()


@pytest.mark.parametrize("name", list(TABLE_3))
def test_table_3_usable_energy(lib, name):
    assert lib[name].usable_energy_kwh(0.9) == pytest.approx(TABLE_3[name], abs=1e-12)


def test_bev_usable_energy_follows_the_formula(lib):
    # E_ini = battery_kWh * max(0, SOC - 0.30)
    assert lib["BEV100"].usable_energy_kwh(0.9) == pytest.approx(54.0 * 0.6)
    assert lib["BEV100"].usable_energy_kwh(0.31) == pytest.approx(0.54)
    assert lib["BEV100"].usable_energy_kwh(1.0) == pytest.approx(54.0 * 0.7)


@pytest.mark.parametrize("name", ["PHEV20", "PHEV40", "PHEV60", "BEV100"])
@pytest.mark.parametrize("soc", [0.0, 0.1, 0.29, 0.3])
def test_soc_at_or_below_target_gives_no_usable_energy(lib, name, soc):
    assert lib[name].usable_energy_kwh(soc) == 0.0


@pytest.mark.parametrize("name", ["CV", "HEV"])
@pytest.mark.parametrize("soc", [0.0, 0.5, 0.9, 1.0])
def test_charge_sustaining_vehicles_have_no_usable_energy(lib, name, soc):
    assert lib[name].usable_energy_kwh(soc) == 0.0
    assert not lib[name].uses_battery


@pytest.mark.parametrize("query", ["phev20", "Phev20", "PHEV20", "bev100", "cv", "hEv"])
def test_lookup_ignores_case(lib, query):
    assert lib[query] is lib[query.upper()]
    assert query in lib


@pytest.mark.parametrize("query, hint", [("PHEV2", "PHEV20"), ("PHEV60x", "PHEV60"),
                                         ("BEV10", "BEV100"), ("bev10", "BEV100"),
                                         ("phev4", "PHEV40")])
def test_unknown_vehicle_suggests_the_closest(lib, query, hint):
    with pytest.raises(VpcroError, match=re.escape(f"did you mean {hint!r}")) as info:
        lib[query]
    message = str(info.value)
    assert f"unknown vehicle {query!r}" in message and "\n" not in message
    assert all(name in message for name in TABLE_2)  # the known names are listed


def test_unknown_vehicle_without_close_name(lib):
    with pytest.raises(VpcroError, match="unknown vehicle 'tractor'") as info:
        lib["tractor"]
    assert "did you mean" not in str(info.value)


def test_unknown_vehicle_in_the_route_api():
    net = vpcro.load_network(vpcro.formats.geojson.shipped_network_path("example-grid"))
    with pytest.raises(VpcroError, match="unknown vehicle 'PHEV2'.*did you mean 'PHEV20'"):
        vpcro.route(net, "A1", "B2", "PHEV2")


def test_library_is_read_fresh_each_time(lib):
    assert load_vehicles() is not lib
    assert list(load_vehicles()) == list(lib)


# --- user vehicle files -------------------------------------------------------------------------

def test_user_file_adds_a_vehicle(tmp_path, lib):
    path = write(tmp_path, """
[vehicles.Truck]
kind = "conventional"
description = "a thirsty pickup"
mass_kg = 2500
mi_per_gal = { low = 24.0, average = 17.0, heavy = 11.0 }
""")
    mine = load_vehicles(path)
    assert list(mine) == [*TABLE_2, "Truck"]
    truck = mine["truck"]
    assert truck.kind == "conventional" and truck.description == "a thirsty pickup"
    assert tuple(truck.mi_per_gal) == (24.0, 17.0, 11.0) and truck.mi_per_kwh is None
    assert truck.specs["mass_kg"] == 2500
    for name in TABLE_2:  # the library is untouched
        assert tuple(mine[name].to_dict().items()) == tuple(lib[name].to_dict().items())


def test_user_vehicle_replaces_library_vehicle_whatever_its_case(tmp_path):
    path = write(tmp_path, """
[vehicles.cv]
kind = "conventional"
mi_per_gal = { low = 40.0, average = 30.0, heavy = 20.0 }
""")
    mine = load_vehicles(path)
    assert len(mine) == 6
    assert tuple(mine["CV"].mi_per_gal) == (40.0, 30.0, 20.0)
    assert "engine_kw" not in mine["CV"].specs  # a replacement, not a merge
    assert tuple(load_vehicles()["CV"].mi_per_gal) == TABLE_2["CV"][2]


def test_user_vehicle_is_used_for_routing(tmp_path):
    path = write(tmp_path, """
[vehicles.CV2]
kind = "conventional"
mi_per_gal = { low = 26.4, average = 16.05, heavy = 8.2 }
""")
    mine = load_vehicles(path)
    net = vpcro.load_network(vpcro.formats.geojson.shipped_network_path("example-grid"))
    half = vpcro.route(net, "A1", "H8", "CV2", vehicles=mine)
    cv = vpcro.route(net, "A1", "H8", "CV")
    # half the mileage in every class: same least-cost route, twice the gasoline
    assert half.nodes == cv.nodes
    assert half.gasoline_gal == pytest.approx(2 * cv.gasoline_gal, rel=1e-12)


def test_base_inherits_and_overrides_target_soc(tmp_path, lib):
    path = write(tmp_path, """
[vehicles.MyPHEV]
base = "PHEV20"
target_soc = 0.2
description = "PHEV20 run down to 20 %"
""")
    mine = load_vehicles(path)
    v, base = mine["MyPHEV"], lib["PHEV20"]
    assert v.kind == "plug-in hybrid"
    assert v.battery_kwh == 9.9
    assert tuple(v.mi_per_gal) == tuple(base.mi_per_gal)
    assert tuple(v.mi_per_kwh) == tuple(base.mi_per_kwh)
    assert v.specs == base.specs
    assert v.target_soc == 0.2
    assert v.description == "PHEV20 run down to 20 %"
    assert v.usable_energy_kwh(0.9) == pytest.approx(9.9 * 0.7)
    assert mine["PHEV20"].target_soc == 0.3  # the base itself is unchanged


def test_base_overrides_a_whole_factor_table(tmp_path):
    path = write(tmp_path, """
[vehicles.Big]
base = "phev40"
battery_kwh = 25.0
mi_per_kwh = { low = 5.0, average = 5.5, heavy = 3.5 }
""")
    v = load_vehicles(path)["Big"]
    assert v.battery_kwh == 25.0
    assert tuple(v.mi_per_kwh) == (5.0, 5.5, 3.5)
    assert tuple(v.mi_per_gal) == TABLE_2["PHEV40"][2]


def test_base_may_be_a_vehicle_defined_earlier_in_the_file(tmp_path):
    path = write(tmp_path, """
[vehicles.A]
base = "HEV"
mass_kg = 1500

[vehicles.B]
base = "A"
description = "second generation"
""")
    mine = load_vehicles(path)
    assert mine["B"].kind == "hybrid" and mine["B"].specs["mass_kg"] == 1500
    assert tuple(mine["B"].mi_per_gal) == TABLE_2["HEV"][2]


def test_base_replacing_itself(tmp_path):
    path = write(tmp_path, """
[vehicles.PHEV20]
base = "PHEV20"
battery_kwh = 12.0
""")
    mine = load_vehicles(path)
    assert len(mine) == 6
    assert mine["PHEV20"].battery_kwh == 12.0
    assert mine["PHEV20"].usable_energy_kwh(0.9) == pytest.approx(12.0 * 0.6)


@pytest.mark.parametrize("spelling", ["plug-in hybrid", "Plug-In Hybrid", "plug_in_hybrid",
                                      "plug in hybrid"])
def test_kind_spellings(tmp_path, spelling):
    path = write(tmp_path, f"""
[vehicles.P]
kind = "{spelling}"
battery_kwh = 10
mi_per_gal = {{ low = 50, average = 60, heavy = 40 }}
mi_per_kwh = {{ low = 5, average = 6, heavy = 4 }}
""")
    assert load_vehicles(path)["P"].kind == "plug-in hybrid"


# --- errors in user files ----------------------------------------------------------------------

GOOD_CV = """kind = "conventional"
mi_per_gal = { low = 40.0, average = 30.0, heavy = 20.0 }
"""
GOOD_PHEV = """kind = "plug-in hybrid"
battery_kwh = 10.0
mi_per_gal = { low = 50.0, average = 60.0, heavy = 40.0 }
mi_per_kwh = { low = 5.0, average = 6.0, heavy = 4.0 }
"""


def test_missing_file(tmp_path):
    rejected(tmp_path / "none.toml", "cannot read")


def test_not_utf8(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(b"[vehicles.X]\nkind = \"\xff\xfe\"\n")
    rejected(path, "not UTF-8 text")


@pytest.mark.parametrize("text", ["[vehicles.X\nkind = 1", "kind = ",
                                  "[vehicles.X]\nkind = 'a'\nkind = 'b'", "= 3"])
def test_invalid_toml(tmp_path, text):
    rejected(write(tmp_path, text), "not valid TOML")


@pytest.mark.parametrize("text", ["", "# nothing\n", "[cars.X]\n" + GOOD_CV, "vehicles = 3\n",
                                  "[vehicles]\n"])
def test_no_vehicles_table(tmp_path, text):
    rejected(write(tmp_path, text), "[vehicles.NAME]")


def test_vehicle_not_a_table(tmp_path):
    rejected(write(tmp_path, "[vehicles]\nX = 3\n"), "vehicle 'X'", "table")


@pytest.mark.parametrize("factors, missing", [
    ("{ low = 40.0, average = 30.0 }", "mi_per_gal.heavy"),
    ("{ average = 30.0, heavy = 20.0 }", "mi_per_gal.low"),
    ("{}", "mi_per_gal.low"),
])
def test_missing_conversion_factor(tmp_path, factors, missing):
    path = write(tmp_path, f'[vehicles.X]\nkind = "conventional"\nmi_per_gal = {factors}\n')
    rejected(path, "vehicle 'X'", missing)


def test_missing_factor_table(tmp_path):
    rejected(write(tmp_path, '[vehicles.X]\nkind = "hybrid"\n'), "vehicle 'X'", "mi_per_gal")
    rejected(write(tmp_path, '[vehicles.X]\nkind = "battery electric"\nbattery_kwh = 50\n'),
             "vehicle 'X'", "mi_per_kwh")


def test_factor_table_not_a_table(tmp_path):
    path = write(tmp_path, '[vehicles.X]\nkind = "conventional"\nmi_per_gal = 30.0\n')
    rejected(path, "vehicle 'X'", "mi_per_gal")


def test_unknown_traffic_class_in_factors(tmp_path):
    path = write(tmp_path, '[vehicles.X]\nkind = "conventional"\n'
                           'mi_per_gal = { low = 40.0, average = 30.0, heavy = 20.0, jam = 9.0 }\n')
    rejected(path, "vehicle 'X'", "mi_per_gal", "'jam'")


@pytest.mark.parametrize("value", ["0", "-30.0", "0.0", "nan", "inf", "-inf", "true", '"30"',
                                   "[30]", "1" * 400])
def test_non_positive_or_non_numeric_factor(tmp_path, value):
    path = write(tmp_path, f'[vehicles.X]\nkind = "conventional"\n'
                           f'mi_per_gal = {{ low = 40.0, average = {value}, heavy = 20.0 }}\n')
    rejected(path, "vehicle 'X'", "mi_per_gal.average")


@pytest.mark.parametrize("key", ["battery_kwh", "mass_kg", "engine_kw", "motor_kw"])
@pytest.mark.parametrize("value", ["0", "-1.5", "nan", "false", '"9.9"'])
def test_non_positive_number_field(tmp_path, key, value):
    body = GOOD_PHEV.replace("battery_kwh = 10.0\n", "") if key == "battery_kwh" else GOOD_PHEV
    path = write(tmp_path, f"[vehicles.X]\n{body}{key} = {value}\n")
    rejected(path, "vehicle 'X'", key)


@pytest.mark.parametrize("kind", ["diesel", "", "electric", "hybrid plug-in"])
def test_unknown_kind(tmp_path, kind):
    path = write(tmp_path, f'[vehicles.X]\nkind = "{kind}"\n'
                           'mi_per_gal = { low = 40.0, average = 30.0, heavy = 20.0 }\n')
    message = rejected(path, "vehicle 'X'", "kind")
    assert all(k in message for k in vpcro.KINDS)


def test_missing_kind(tmp_path):
    path = write(tmp_path,
                 '[vehicles.X]\nmi_per_gal = { low = 40.0, average = 30.0, heavy = 20.0 }\n')
    rejected(path, "vehicle 'X'", "kind")


@pytest.mark.parametrize("field", ["colour", "mpg", "battery", "targetsoc"])
def test_unknown_field(tmp_path, field):
    path = write(tmp_path, f"[vehicles.X]\n{GOOD_CV}{field} = 1\n")
    rejected(path, "vehicle 'X'", f"unknown field '{field}'")


def test_unknown_field_with_base(tmp_path):
    rejected(write(tmp_path, '[vehicles.X]\nbase = "CV"\ncolor = "red"\n'), "vehicle 'X'",
             "unknown field 'color'")


@pytest.mark.parametrize("kind", ["plug-in hybrid", "battery electric"])
def test_missing_battery_for_plug_in(tmp_path, kind):
    path = write(tmp_path, f'[vehicles.X]\nkind = "{kind}"\n'
                           'mi_per_gal = { low = 50.0, average = 60.0, heavy = 40.0 }\n'
                           'mi_per_kwh = { low = 5.0, average = 6.0, heavy = 4.0 }\n')
    rejected(path, "vehicle 'X'", "battery_kwh")


@pytest.mark.parametrize("kind", ["conventional", "hybrid"])
def test_electric_factors_on_a_charge_sustaining_vehicle(tmp_path, kind):
    path = write(tmp_path, f"[vehicles.X]\n{GOOD_CV.replace('conventional', kind)}"
                           "mi_per_kwh = { low = 5.0, average = 6.0, heavy = 4.0 }\n")
    rejected(path, "vehicle 'X'", "mi_per_kwh")


def test_gasoline_factors_on_a_battery_electric_vehicle(tmp_path):
    path = write(tmp_path, "[vehicles.X]\n"
                           + GOOD_PHEV.replace("plug-in hybrid", "battery electric"))
    rejected(path, "vehicle 'X'", "mi_per_gal")


# A target of 1 would leave no charge usable at any SOC: not the powertrain its kind says.
@pytest.mark.parametrize("value", ["1.5", "-0.1", "nan", "true", '"0.3"', "1", "1.0"])
def test_target_soc_outside_unit_interval(tmp_path, value):
    path = write(tmp_path, f"[vehicles.X]\n{GOOD_PHEV}target_soc = {value}\n")
    rejected(path, "vehicle 'X'", "target_soc must be a fraction in [0, 1)")


@pytest.mark.parametrize("value", ["0", "0.0", "0.999"])
def test_target_soc_at_the_bounds(tmp_path, value):
    v = load_vehicles(write(tmp_path, f"[vehicles.X]\n{GOOD_PHEV}target_soc = {value}\n"))["X"]
    assert v.target_soc == float(value)
    assert v.usable_energy_kwh(1.0) == pytest.approx(10.0 * (1.0 - float(value)))


def test_unknown_base(tmp_path):
    message = rejected(write(tmp_path, '[vehicles.Mine]\nbase = "PHEV99"\n'), "vehicle 'Mine'",
                       "base", "'PHEV99'")
    assert "did you mean" in message


def test_base_defined_later_is_unknown(tmp_path):
    path = write(tmp_path, f'[vehicles.B]\nbase = "A"\n\n[vehicles.A]\n{GOOD_CV}')
    rejected(path, "vehicle 'B'", "base", "'A'")


def test_error_in_inherited_vehicle_names_the_field(tmp_path):
    path = write(tmp_path, '[vehicles.Mine]\nbase = "PHEV20"\ntarget_soc = 2\n')
    rejected(path, "vehicle 'Mine'", "target_soc")


# --- prices and state of charge -------------------------------------------------------------------

def test_default_prices_are_table_4():
    p = Prices()
    assert (p.electricity_usd_per_kwh, p.gasoline_usd_per_gal) == (0.114, 2.75)


@pytest.mark.parametrize("value", [0, 0.0, -0.114, math.nan, math.inf, -math.inf, True, "0.114",
                                   None, 5e-324, 1e-300, 1e300, 1e308,
                                   pytest.param(10 ** 400, id="huge-int")])
@pytest.mark.parametrize("which", ["electricity", "gasoline"])
def test_prices_reject_non_positive(value, which):
    kwargs = {"electricity_usd_per_kwh" if which == "electricity" else "gasoline_usd_per_gal":
              value}
    with pytest.raises(VpcroError, match=which) as info:
        Prices(**kwargs)
    assert "\n" not in str(info.value)


def test_prices_accept_positive():
    p = Prices(0.3, 5)
    assert (p.electricity_usd_per_kwh, p.gasoline_usd_per_gal) == (0.3, 5)
    assert type(p.gasoline_usd_per_gal) is float


def test_prices_cost_is_the_cost_model_on_numbers_and_arrays(lib, worked_example):
    p = Prices(0.3, 5.25)
    rng = np.random.default_rng(7)
    kwh, gal = rng.uniform(0, 3, 200), rng.uniform(0, 0.5, 200)
    got = p.cost(kwh, gal)
    assert got.shape == (200,)
    # Bit for bit the formula, element by element, as Python's floats compute it.
    assert got.tolist() == [0.3 * k + 5.25 * g for k, g in zip(kwh.tolist(), gal.tolist())]
    assert p.cost(2.0, 0.1) == 0.3 * 2.0 + 5.25 * 0.1
    assert p.cost(kwh[:, None], gal[None, :3]).shape == (200, 3)  # broadcasts
    # A priced route's segments cost what Prices.cost says of their energy.
    r = vpcro.route(worked_example, "A", "D", lib["PHEV20"], soc=0.35, prices=p)
    assert r.gasoline_gal > 0 < r.electricity_kwh  # the battery runs out on the way
    assert np.array_equal(r.segment_cost_usd, p.cost(r.segment_kwh, r.segment_gal))


def test_prices_at_the_ends_of_their_ranges():
    # _checks.ELECTRICITY_USD_PER_KWH and GASOLINE_USD_PER_GAL; docs/limits.md
    Prices(1e-4, 1e-3)
    Prices(100, 1000)
    with pytest.raises(VpcroError, match=r"^price electricity_usd_per_kwh must be a number in "
                                         r"\[0.0001, 100\] \$/kWh, got 100.00000000000001$"):
        Prices(math.nextafter(100, math.inf), 2.75)


@pytest.mark.parametrize("soc", [-0.1, 1.1, math.nan, math.inf, True, False, "0.5", None, -1e-12,
                                 pytest.param(10 ** 400, id="huge-int")])
def test_check_soc_rejects(soc, lib):
    with pytest.raises(VpcroError, match=r"soc must be a fraction in \[0, 1\]") as info:
        check_soc(soc)
    assert "\n" not in str(info.value)
    with pytest.raises(VpcroError):
        lib["PHEV20"].usable_energy_kwh(soc)
    with pytest.raises(VpcroError):
        lib["CV"].usable_energy_kwh(soc)  # validated even where the SOC does not matter


@pytest.mark.parametrize("soc", [0, 0.0, 0.5, 1, 1.0])
def test_check_soc_accepts(soc):
    assert check_soc(soc) == float(soc)
    assert type(check_soc(soc)) is float


def test_check_soc_names_the_place():
    with pytest.raises(VpcroError, match=r"^row 3: soc must"):
        check_soc(2, where="row 3: soc")


# --- ranges and sizes: what would make a cost infinite or a read unbounded ----------------------

@pytest.mark.parametrize("field, value, needle", [
    ("mi_per_gal", "{ low = 5e-324, average = 30.0, heavy = 20.0 }",
     "mi_per_gal.low must be a number in [0.1, 1000] mi/gal, got 5e-324"),
    ("mi_per_gal", "{ low = 40.0, average = 1001.0, heavy = 20.0 }", "mi_per_gal.average"),
    ("mi_per_kwh", "{ low = 5.0, average = 6.0, heavy = 1e300 }", "mi_per_kwh.heavy"),
    ("mi_per_kwh", "{ low = 0.001, average = 6.0, heavy = 4.0 }", "mi_per_kwh.low"),
    ("battery_kwh", "1e-320", "battery_kwh must be a number in [0.01, 2000] kWh"),
    ("battery_kwh", "5000.0", "battery_kwh"),
    ("battery_kwh", "0", "battery_kwh"),
    ("engine_kw", "1e9", "engine_kw must be a number in [0.1, 5000] kW"),
    ("motor_kw", "0.01", "motor_kw"),
    ("mass_kg", "1", "mass_kg must be a number in [10, 100000] kg"),
])
def test_vehicle_fields_outside_their_ranges(tmp_path, field, value, needle):
    lines = [line for line in GOOD_PHEV.splitlines() if not line.startswith(field)]
    path = write(tmp_path, "[vehicles.X]\n" + "\n".join(lines) + f"\n{field} = {value}\n")
    message = rejected(path, "vehicle 'X'", needle)
    assert len(message) < 300


def test_vehicle_fields_at_the_ends_of_their_ranges(tmp_path):
    low = write(tmp_path, '[vehicles.LO]\nkind = "plug-in hybrid"\nbattery_kwh = 0.01\n'
                          'target_soc = 0.0\nengine_kw = 0.1\nmass_kg = 10\n'
                          'mi_per_gal = { low = 0.1, average = 0.1, heavy = 0.1 }\n'
                          'mi_per_kwh = { low = 0.01, average = 0.01, heavy = 0.01 }\n'
                          '[vehicles.HI]\nkind = "plug-in hybrid"\nbattery_kwh = 2000\n'
                          'target_soc = 0.9999\nmotor_kw = 5000\nmass_kg = 100000\n'
                          'mi_per_gal = { low = 1000, average = 1000, heavy = 1000 }\n'
                          'mi_per_kwh = { low = 100, average = 100, heavy = 100 }\n')
    lib = load_vehicles(low)
    assert list(lib["LO"].mi_per_gal) == [0.1] * 3 and list(lib["HI"].mi_per_kwh) == [100.0] * 3


def test_a_device_is_not_read_as_a_vehicle_file():
    with pytest.raises(VpcroError, match=r"^/dev/zero: cannot read vehicle file: not a regular "
                                         r"file$"):
        load_vehicles("/dev/zero")


def test_a_vehicle_file_over_its_size_limit_is_refused(tmp_path):
    from vpcro.core.vehicles import MAX_VEHICLE_FILE_BYTES

    path = write(tmp_path, "[vehicles.X]\n" + GOOD_CV + "#" * MAX_VEHICLE_FILE_BYTES + "\n")
    rejected(path, "vehicle file larger than 1 MiB")


@pytest.mark.parametrize("text", ["a = " + "[" * 3000 + "]" * 3000,
                                  "a = " + "{ b = " * 3000 + "1" + " }" * 3000,
                                  "a = " + "9" * 5000])
def test_toml_the_parser_cannot_take_is_not_valid_toml(tmp_path, text):
    rejected(write(tmp_path, text), "not valid TOML")


def test_an_unknown_name_of_any_length_is_one_short_line(lib):
    for name in ("X" * 100_000, 10 ** 5000, None, ["CV"]):
        with pytest.raises(vpcro.UnknownVehicleError) as info:
            lib[name]
        assert len(str(info.value)) < 300
    with pytest.raises(VpcroError, match="unknown kind") as info:
        vpcro.core.vehicles.vehicle_from_dict("X", {"kind": 10 ** 5000})
    assert len(str(info.value)) < 300


# --- equality -------------------------------------------------------------------------------------

def test_a_vehicle_equals_a_copy_of_itself_and_hashes_alike(lib):
    from dataclasses import replace

    for v in lib.values():
        twin = replace(v)
        assert twin is not v and twin == v and not (twin != v)
        assert hash(twin) == hash(v)
        assert {v: 1}[twin] == 1 and len({v, twin}) == 1
    cv = lib["CV"]
    assert load_vehicles()["CV"] == cv  # read again, the same vehicle
    assert replace(cv, name="other") != cv
    assert replace(cv, mi_per_gal=cv.mi_per_gal * 1.01) != cv
    assert replace(lib["PHEV20"], battery_kwh=12.0) != lib["PHEV20"]
    assert replace(lib["PHEV20"], target_soc=0.25) != lib["PHEV20"]
    assert cv != lib["HEV"] and cv != "CV"
    assert vpcro.make_cases([cv], [0.9]) == vpcro.make_cases([replace(cv)], [0.9])
