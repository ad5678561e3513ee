"""vpcro: vehicle-powertrain-connected route optimization.

Routing that minimises what a trip costs a given vehicle (conventional, hybrid, plug-in hybrid or
battery electric, at its state of charge) next to the shortest and fastest routes, all priced with
one cost model (Qiao and Karabasoglu).

    >>> import vpcro
    >>> net = vpcro.load_network()               # the shipped default city
    >>> r = vpcro.route(net, 25291550, 25469824, "PHEV20", soc=0.4)
    >>> c = vpcro.compare(net, 25291550, 25469824, "CV")  # the three strategies side by side
    >>> vpcro.prepare(net)  # many point queries to come: a contraction hierarchy answers them
    >>> s = vpcro.pareto_routes(net, 25291550, 25469824, "PHEV20", soc=0.35)  # money vs time
    >>> s.for_value_of_time(15.0)  # the least money + 15 $/h x hours, picked from the set
    >>> vpcro.value_of_time_route(net, 25291550, 25469824, "CV", value_of_time=15.0)
    >>> vpcro.cheapest_within(net, 25291550, 25469824, "CV", extra_minutes=5)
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
from .core.routes import (
    Comparison,
    Route,
    compare,
    compare_many,
    price_route,
    price_routes,
    price_trees,
    route,
)
from .core.pareto import ParetoSet, cheapest_within, pareto_routes, value_of_time_route
from .core.search import Tree, Trees, least_cost_tree, shortest_tree, tree, trees
from .core.traffic import CLASSES, DRIVE_CYCLES, SPEED_MPH
from .core.vehicles import KINDS, Prices, Vehicle, VehicleLibrary, load_vehicles
from .core.vocabulary import OBJECTIVES
from .formats.cch_index import prepare
from .formats.geojson import default_network_path, load_network
from .obd.calibration import Calibration, calibrate
from .obd.log import DriveLog, read_log
from .study import make_cases, run_study, write_study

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
