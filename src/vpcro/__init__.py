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
    "Outcome", "Prices", "Query", "Route", "TooFarError", "Tree", "Trees", "UnknownNodeError",
    "UnknownVehicleError", "Vehicle", "VehicleLibrary", "VpcroError", "answer", "answer_many",
    "build_network", "calibrate", "compare", "compare_many", "default_network_path",
    "least_cost_tree", "load_network", "load_vehicles", "make_cases", "prepare", "price_route",
    "price_routes", "price_trees", "read_log", "resolve_endpoint", "route", "run_batch",
    "run_queries", "run_study", "shortest_tree", "tree", "trees", "write_study",
]
