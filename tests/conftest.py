"""Shared fixtures: the library, and the worked-example network of model.md."""

from __future__ import annotations

import os

import pytest

import vpcro
from vpcro.core.network import build_network
from vpcro.formats.geojson import DEFAULT_NETWORK_ENV

# Tests route on the small Helsinki network where they name none (a service built with no
# network, a command run in process); the default network, Porto, is tested by name and where a
# test clears this variable.
os.environ[DEFAULT_NETWORK_ENV] = "helsinki"


@pytest.fixture(scope="session")
def library() -> vpcro.VehicleLibrary:
    return vpcro.load_vehicles()


@pytest.fixture(scope="session")
def worked_example() -> vpcro.Network:
    """model.md's route A -> B -> C -> D: 2 mi low, 1 mi heavy, 3 mi average."""
    return build_network(["A", "B", "C", "D"], [0.0, 0.01, 0.02, 0.03], [0.0] * 4,
                         tail=[0, 1, 2], head=[1, 2, 3], length_mi=[2.0, 1.0, 3.0],
                         traffic=[0, 2, 1])
