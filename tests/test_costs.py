"""The cost model on a few segments, computed by hand from the paper's tables (model.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import vpcro
from vpcro.core.network import build_network
from vpcro.core.pricing import price_route

P_ELE, P_GAS = 0.114, 2.75


def one_segment(miles: float, traffic: int) -> vpcro.Network:
    return build_network(["a", "b"], [0.0, 0.01], [0.0, 0.0], tail=[0], head=[1],
                         length_mi=[miles], traffic=[traffic])


# (vehicle, traffic code, mi/gal or mi/kWh from Tables 2) for one 1.5-mile segment at SOC 0.9
GAS_FACTORS = {"CV": (52.8, 32.1, 16.4), "HEV": (59.7, 69.5, 48.0)}
ELECTRIC_FACTORS = {"PHEV20": (5.7, 6.2, 4.2), "PHEV40": (5.7, 6.0, 4.1),
                    "PHEV60": (5.6, 5.7, 3.8), "BEV100": (4.8, 5.2, 3.1)}


@pytest.mark.parametrize("name", sorted(GAS_FACTORS))
@pytest.mark.parametrize("traffic", [0, 1, 2])
def test_gasoline_vehicles_pay_gasoline_per_mile(library, name, traffic):
    r = price_route(one_segment(1.5, traffic), [0], library[name], soc=0.9)
    gal = 1.5 / GAS_FACTORS[name][traffic]
    assert r.gasoline_gal == pytest.approx(gal, rel=1e-12)
    assert r.cost_usd == pytest.approx(P_GAS * gal, rel=1e-12)
    assert r.electricity_kwh == 0.0 and r.feasible and r.switch_to_gasoline_mi is None


@pytest.mark.parametrize("name", sorted(ELECTRIC_FACTORS))
@pytest.mark.parametrize("traffic", [0, 1, 2])
def test_plug_ins_pay_electricity_while_the_battery_lasts(library, name, traffic):
    r = price_route(one_segment(1.5, traffic), [0], library[name], soc=0.9)
    kwh = 1.5 / ELECTRIC_FACTORS[name][traffic]
    assert r.electricity_kwh == pytest.approx(kwh, rel=1e-12)
    assert r.cost_usd == pytest.approx(P_ELE * kwh, rel=1e-12)
    assert r.gasoline_gal == 0.0 and r.feasible


def test_table_3_usable_energy(library):
    assert library["PHEV20"].usable_energy_kwh(0.9) == pytest.approx(5.94)
    assert library["PHEV40"].usable_energy_kwh(0.9) == pytest.approx(11.94)
    assert library["PHEV60"].usable_energy_kwh(0.9) == pytest.approx(18.12)


def test_phev_partial_segment_splits_at_the_battery_limit(library):
    # PHEV20 at SOC 0.32: 9.9 * 0.02 = 0.198 kWh usable; 3 mi of average traffic needs 3/6.2 kWh.
    r = price_route(one_segment(3.0, 1), [0], library["PHEV20"], soc=0.32)
    e_rem = 9.9 * 0.02
    electric_mi = 6.2 * e_rem
    gal = (3.0 - electric_mi) / 69.4
    assert r.electricity_kwh == pytest.approx(e_rem, rel=1e-12)
    assert r.gasoline_gal == pytest.approx(gal, rel=1e-12)
    assert r.cost_usd == pytest.approx(P_ELE * e_rem + P_GAS * gal, rel=1e-12)
    assert r.switch_to_gasoline_mi == pytest.approx(electric_mi, rel=1e-12)


@pytest.mark.parametrize("soc", [0.3, 0.2, 0.0])
def test_phev_at_or_below_target_soc_runs_on_gasoline(library, soc):
    r = price_route(one_segment(2.0, 2), [0], library["PHEV40"], soc=soc)
    assert r.electricity_kwh == 0.0
    assert r.cost_usd == pytest.approx(P_GAS * 2.0 / 43.1, rel=1e-12)
    assert r.switch_to_gasoline_mi == 0.0


def test_hev_cost_does_not_depend_on_soc(library, worked_example):
    costs = {price_route(worked_example, [0, 1, 2], library["HEV"], soc=s).cost_usd
             for s in (0.0, 0.3, 0.9, 1.0)}
    assert len(costs) == 1


def test_bev_infeasible_route_is_priced_and_flagged(library, worked_example):
    r = price_route(worked_example, [0, 1, 2], library["BEV100"], soc=0.31)
    need = 2 / 4.8 + 1 / 3.1 + 3 / 5.2
    assert not r.feasible
    assert r.electricity_kwh == pytest.approx(need, rel=1e-12)
    assert r.usable_kwh == pytest.approx(54.0 * 0.01)
    assert r.cost_usd == pytest.approx(P_ELE * need, rel=1e-12)
    assert "1.316 kWh" in r.message and "0.540 kWh" in r.message


# model.md's worked example table, to its printed precision.
WORKED = [("CV", 0.9, 0.52886, 0.0, 0.19231, True), ("HEV", 0.9, 0.26812, 0.0, 0.09750, True),
          ("PHEV20", 0.90, 0.12230, 1.07284, 0.0, True),
          ("PHEV20", 0.35, 0.19906, 0.49500, 0.05186, True),
          ("PHEV20", 0.20, 0.27291, 0.0, 0.09924, True),
          ("BEV100", 0.90, 0.15004, 1.31617, 0.0, True),
          ("BEV100", 0.31, 0.15004, 1.31617, 0.0, False)]


@pytest.mark.parametrize("name,soc,cost,kwh,gal,feasible", WORKED)
def test_worked_example(library, worked_example, name, soc, cost, kwh, gal, feasible):
    r = price_route(worked_example, [0, 1, 2], library[name], soc=soc)
    assert round(r.cost_usd, 5) == cost
    assert round(r.electricity_kwh, 5) == kwh
    assert round(r.gasoline_gal, 5) == gal
    assert r.feasible is feasible
    assert r.distance_mi == 6.0
    assert r.time_h == pytest.approx(2 / 48.28 + 1 / 7.05 + 3 / 19.58, rel=1e-12)
    assert r.distance_by_traffic_mi == {"low": 2.0, "average": 3.0, "heavy": 1.0}


def test_worked_example_switch_point(library, worked_example):
    r = price_route(worked_example, [0, 1, 2], library["PHEV20"], soc=0.35)
    # "battery runs out 0.6053 mi into B -> C", which starts 2 mi from A.
    assert r.switch_to_gasoline_mi == pytest.approx(2.0 + 0.6053, abs=5e-5)
    assert r.nodes == ["A", "B", "C", "D"]


def test_expensive_electricity_still_uses_the_battery_first(library, worked_example):
    prices = vpcro.Prices(electricity_usd_per_kwh=0.60)
    r = price_route(worked_example, [0, 1, 2], library["PHEV20"], soc=0.9, prices=prices)
    assert r.gasoline_gal == 0.0
    assert r.cost_usd == pytest.approx(0.60 * (2 / 5.7 + 1 / 4.2 + 3 / 6.2), rel=1e-12)


def test_tree_value_matches_priced_route(library, worked_example):
    for name in library:
        for soc in (0.9, 0.35, 0.2):
            t = vpcro.least_cost_tree(worked_example, 0, library[name], soc=soc)
            r = price_route(worked_example, t.path(3), library[name], soc=soc)
            assert math.isclose(t.value[3], r.cost_usd, rel_tol=1e-12)
            assert np.array_equal(t.path(3), [0, 1, 2])
