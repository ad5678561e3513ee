"""The study with and without tolls: at which other toll rate a network is studied beside the
main study's, and from which origins (the policy ``vpcro study`` follows by default).

The paper's study has no tolls (``Prices.toll_rate_usd_per_mi`` 0); a network with tolled
segments and a toll rate of its own (``Network.toll_rate``: Porto's motorway toll) is also
studied at that rate, on the compared periods' sample of origins (``periods.compare_origins``),
so that the report can say what tolls do to the paper's findings at a small share of the
study's time.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._checks import TOLL_RATE_USD_PER_MI
from .._errors import VpcroError
from ..core.network import Network
from ..core.vehicles import Prices
from .periods import compare_origins


@dataclass(frozen=True, eq=False)
class CompareTolls:
    """The study at another toll rate, to run beside the main one (``StudyOptions.tolls``).

    Attributes
    ----------
    rate : float
        The toll rate, $ per tolled mile (``_checks.TOLL_RATE_USD_PER_MI``).
    source : str
        Where the rate comes from (the network's metadata, or the option that gave it).
    origins : numpy.ndarray or None
        Its origins (node indices; None for every node).
    """

    rate: float
    source: str
    origins: np.ndarray | None = None

    def prices(self, prices: Prices) -> Prices:
        """``prices`` with this toll rate."""
        return replace(prices, toll_rate_usd_per_mi=self.rate)


def compared_tolls(net: Network, prices: Prices, chosen: np.ndarray, *,
                   rate: float | None = None, source: str = "",
                   count: int | None = None, seed: int | None = 0) -> CompareTolls | None:
    """The other toll rate to study beside ``prices``' one, as ``StudyOptions.tolls``.

    Parameters
    ----------
    net : Network
        The studied network.
    prices : Prices
        The main study's prices.
    chosen : numpy.ndarray
        The main study's origins.
    rate : float, optional
        The rate to compare with (checked); by default the network's own
        (``Network.toll_rate``), when it has one and tolled segments.
    source : str
        Where ``rate`` comes from, when given.
    count, seed
        The sample of origins, as for ``periods.compare_origins``.

    Returns
    -------
    CompareTolls or None
        None when there is nothing to compare: the network has no tolled segments or, by
        default, no rate of its own, or the rate is the main study's.

    Raises
    ------
    VpcroError
        When ``rate`` is outside its range, or given for a network without tolled segments.
    """
    if rate is not None:
        rate = TOLL_RATE_USD_PER_MI.check(rate, "--compare-toll-rate")
        if not net.has_tolls:
            raise VpcroError(f"--compare-toll-rate: {net.source or 'the network'} has no tolled "
                             f"segments, so every toll rate studies the same routes")
    elif net.has_tolls and net.toll_rate is not None:
        rate, source = net.toll_rate
    if rate is None or not net.has_tolls or rate == prices.toll_rate_usd_per_mi:
        return None
    return CompareTolls(rate, source, compare_origins(net, chosen, count, seed))
