"""Shared geodesy: one WGS84 ellipsoid, and points as unit vectors for nearest-point search."""

from __future__ import annotations

import math
from functools import cache

import numpy as np


@cache
def geod():
    """The WGS84 ellipsoid (pyproj ``Geod``), made once: it is costly to construct."""
    from pyproj import Geod

    return Geod(ellps="WGS84")


def unit_vectors(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """Points on the unit sphere, ``(n, 3)``: chord length orders them as arc length does."""
    lam, phi = np.radians(lon), np.radians(lat)
    return np.column_stack((np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)))


def unit_vector(lon: float, lat: float) -> tuple[float, float, float]:
    """One point's ``unit_vectors`` (a service snaps one or two per request: without numpy's
    per-call overhead it costs a thirtieth)."""
    lam, phi = math.radians(lon), math.radians(lat)
    return math.cos(phi) * math.cos(lam), math.cos(phi) * math.sin(lam), math.sin(phi)
