"""vpcro: vehicle-powertrain-connected route optimization.

Routing that minimises what a trip costs a given vehicle (conventional, hybrid, plug-in hybrid or
battery electric, at its state of charge) next to the shortest and fastest routes, all priced with
one cost model (Qiao and Karabasoglu).

    >>> import vpcro
    >>> net = vpcro.load_network()      # the shipped default network, Porto's main roads
    >>> net
    Network(2820 nodes, 4392 segments, source='porto.geojson')
    >>> r = vpcro.route(net, 25632422, 90378710, "PHEV20", soc=0.4)  # two node ids
    >>> round(r.distance_mi, 2), round(r.cost_usd, 4), r.feasible
    (4.99, 0.1012, True)
    >>> c = vpcro.compare(net, 25632422, 90378710, "CV")  # the three strategies side by side
    >>> sorted(c.routes)
    ['cost', 'distance', 'time']
    >>> hierarchy = vpcro.prepare(net)  # many point queries to come: a hierarchy answers them
    >>> a, b = 1218949616, 26122781
    >>> s = vpcro.pareto_routes(net, a, b, "PHEV20", soc=0.35)  # money against time
    >>> [(round(r.cost_usd, 3), round(r.time_h * 60, 1)) for r in s.routes]  # $, minutes
    [(0.581, 30.0), (0.67, 24.3), (0.672, 23.6)]
    >>> r = s.for_value_of_time(15.0)  # least money + 15 $/h x hours, picked from the set
    >>> r.cost_usd == vpcro.value_of_time_route(net, a, b, "PHEV20", soc=0.35,
    ...                                         value_of_time=15.0).cost_usd
    True
    >>> r = vpcro.cheapest_within(net, a, b, "PHEV20", soc=0.35, extra_minutes=5)
    >>> round(r.cost_usd, 3), round(r.time_h * 60, 1)  # at most 5 minutes over the fastest
    (0.67, 24.3)
"""

from ._errors import (
    InvalidVehicleError,
    NoRouteError,
    TooFarError,
    UnknownNodeError,
    UnknownVehicleError,
    VpcroError,
)
from ._version import __version__  # noqa: F401  (vpcro.__version__)
from .core.batch import Outcome, run_batch, run_queries
from .core.endpoints import Endpoint, resolve_endpoint
from .core.network import Network, build_network
from .core.queries import Answer, Query, answer, answer_many
from .core.compare import compare, compare_many, route
from .core.pricing import price_route, price_routes
from .core.results import Comparison, Route
from .core.pareto import ParetoSet, cheapest_within, pareto_routes, value_of_time_route
from .core.search import Tree, Trees, least_cost_tree, shortest_tree, tree, trees
from .core.traffic import CLASSES, DRIVE_CYCLES, SPEED_MPH
from .core.vehicles import KINDS, Prices, Vehicle, VehicleLibrary, load_vehicles
from .core.vocabulary import OBJECTIVES
from .formats.cch_index import prepare
from .formats.geojson import default_network_path
from .formats.network_files import load_network
from .obd.calibration import Calibration, calibrate
from .obd.log import DriveLog, read_log
from .study import make_cases, run_study, write_study
from .study.pricing import price_trees

__all__ = [
    "CLASSES", "DRIVE_CYCLES", "KINDS", "OBJECTIVES", "SPEED_MPH", "Answer", "Calibration",
    "Comparison", "DriveLog", "Endpoint", "InvalidVehicleError", "Network", "NoRouteError",
    "Outcome", "ParetoSet", "Prices", "Query", "Route", "TooFarError", "Tree", "Trees",
    "UnknownNodeError", "UnknownVehicleError", "Vehicle", "VehicleLibrary", "VpcroError", "answer",
    "answer_many", "build_network", "calibrate", "cheapest_within", "compare", "compare_many",
    "default_network_path", "least_cost_tree", "load_network", "load_vehicles", "make_cases",
    "pareto_routes", "prepare", "price_route", "price_routes", "price_trees", "read_log",
    "resolve_endpoint", "route", "run_batch", "run_queries", "run_study", "shortest_tree", "tree",
    "trees", "value_of_time_route", "write_study",
]
