"""The routing service's request and response bodies (pydantic models, so OpenAPI describes them).

Requests are strict about what they accept (unknown fields, non-finite numbers, a number
outside its physical range are all 422s); responses carry the routing core's figures unchanged.
The choices, defaults and ranges are the core's (``core.vocabulary``, ``core.vehicles``, the
``Range`` objects of ``_checks``, docs/limits.md), never spelt here: a value this service accepts
is one the library accepts, and the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, Literal, Mapping, Sequence, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    StrictStr,
    ValidationError,
    WrapValidator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from .. import _checks
from .._checks import Range
from ..core.network import MAX_NODE_ID_CHARS
from ..core.pareto import PARETO_OBJECTIVE
from ..core.tradeoffs import VALUE_OF_TIME_KEY, WITHIN_KEY, asks_for_tradeoffs
from ..core.vehicles import INLINE_VEHICLE_NAME
from ..core.vehicles import DEFAULT_SOC, KINDS, Prices
from ..core.turns import MANOEUVRES, UNITS
from ..core.vocabulary import OBJECTIVES

#: The largest number of routes one ``POST /v1/batch`` may ask for.
MAX_BATCH_ITEMS = 100
#: The longest log ``POST /v1/calibrate`` takes, in characters (the body limit applies too).
MAX_LOG_CHARS = 16 << 20

# Literal over a tuple is Literal over its items.
Objective = Literal[OBJECTIVES]  # type: ignore[valid-type]
#: What a request may ask for: the strategies' routes, and the Pareto set of money against time.
REQUEST_OBJECTIVES: tuple[str, ...] = (*OBJECTIVES, PARETO_OBJECTIVE)
RequestObjective = Literal[REQUEST_OBJECTIVES]  # type: ignore[valid-type]
#: What an answer's route is: a strategy's, a money-against-time option's or a Pareto route.
ROUTE_OBJECTIVES: tuple[str, ...] = (*OBJECTIVES, VALUE_OF_TIME_KEY, WITHIN_KEY,
                                     PARETO_OBJECTIVE)
RouteObjective = Literal[ROUTE_OBJECTIVES]  # type: ignore[valid-type]
Kind = Literal[KINDS]  # type: ignore[valid-type]
Units = Literal[UNITS]  # type: ignore[valid-type]
Manoeuvre = Literal[MANOEUVRES]  # type: ignore[valid-type]


def ranged(valid: Range, description: str | None = None) -> Any:
    """A request number checked against a ``_checks.Range``, its ends open or closed as the
    range's are (so OpenAPI shows the documented range).

    Parameters
    ----------
    valid
        The range.
    description
        The field's description; by default the range's unit.

    Returns
    -------
    typing.Annotated
        A strict float (a JSON string or boolean is refused, not read as a number).
    """
    low = {"gt": valid.low} if valid.low_open else {"ge": valid.low}
    high = {"lt": valid.high} if valid.high_open else {"le": valid.high}
    return Annotated[float, Field(strict=True, **low, **high,
                                  description=description or valid.unit or None)]


Position = Annotated[
    tuple[ranged(_checks.LONGITUDE_DEG), ranged(_checks.LATITUDE_DEG)],
    Field(description="[lon, lat] in WGS84 degrees, snapped to the nearest node")]
# A text id is at most as long as a network's may be (core.network.node_id_problem); an integer
# of any length is looked up (JSON numbers stop at 4,300 digits) and answered "unknown node".
NodeId = Union[StrictInt, Annotated[StrictStr, Field(min_length=1, max_length=MAX_NODE_ID_CHARS)]]
Endpoint = Union[NodeId, Position]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class GasolineFactors(_Strict):
    """Charge-sustaining miles per US gallon, per traffic class."""

    low: ranged(_checks.MI_PER_GAL)
    average: ranged(_checks.MI_PER_GAL)
    heavy: ranged(_checks.MI_PER_GAL)


class ElectricFactors(_Strict):
    """Charge-depleting miles per kWh, per traffic class."""

    low: ranged(_checks.MI_PER_KWH)
    average: ranged(_checks.MI_PER_KWH)
    heavy: ranged(_checks.MI_PER_KWH)


class VehicleSpec(_Strict):
    """A vehicle given in full (e.g. with measured conversion factors), in the vehicle file's
    schema; with ``base`` it takes every field it leaves out from that library vehicle."""

    name: Annotated[str, Field(min_length=1, max_length=100)] = INLINE_VEHICLE_NAME
    base: Annotated[str, Field(min_length=1, max_length=100)] | None = None
    kind: Kind | None = None
    description: Annotated[str, Field(max_length=500)] | None = None
    battery_kwh: ranged(_checks.BATTERY_KWH) | None = None
    target_soc: ranged(_checks.TARGET_SOC) | None = None
    mi_per_gal: GasolineFactors | None = Field(None, description="charge-sustaining miles per "
                                                                 "US gallon")
    mi_per_kwh: ElectricFactors | None = Field(None, description="charge-depleting miles per kWh")
    # Descriptive fields, so that any vehicle this service answers with can be sent back.
    engine_kw: ranged(_checks.POWER_KW) | None = None
    motor_kw: ranged(_checks.POWER_KW) | None = None
    mass_kg: ranged(_checks.MASS_KG) | None = None
    source: Annotated[str, Field(max_length=500)] | None = None


class PricesIn(_Strict):
    """Energy prices: electricity in $/kWh, gasoline in $/US gallon (Table 4's by default), and
    the toll per mile of tolled road (by default the service's rate: ``GET /v1/network``'s
    ``toll_rate``)."""

    electricity_usd_per_kwh: ranged(_checks.ELECTRICITY_USD_PER_KWH) = (
        Prices().electricity_usd_per_kwh)
    gasoline_usd_per_gal: ranged(_checks.GASOLINE_USD_PER_GAL) = Prices().gasoline_usd_per_gal
    toll_rate_usd_per_mi: ranged(_checks.TOLL_RATE_USD_PER_MI,
                                 "$ per mile of tolled road") | None = None


class RouteRequest(_Strict):
    """One origin-destination query for one vehicle."""

    origin: Endpoint = Field(description="a node id, or [lon, lat]")
    destination: Endpoint = Field(description="a node id, or [lon, lat]")
    vehicle: Union[Annotated[str, Field(min_length=1, max_length=100)], VehicleSpec] = Field(
        description="a library vehicle's name (GET /v1/vehicles), or a full definition")
    soc: ranged(_checks.SOC, "state of charge at the start") = DEFAULT_SOC
    prices: PricesIn | None = None
    objectives: Annotated[list[RequestObjective], Field(
        min_length=1, max_length=len(REQUEST_OBJECTIVES),
        description="the strategies whose routes to give; \"pareto\" also gives the Pareto "
                    "set of money against time (`pareto` in the answer)")] = list(OBJECTIVES)
    units: Units | None = Field(None, description="units of the turn lists' distances; by "
                                                  "default the network's (metadata.units), "
                                                  "else imperial")
    value_of_time: ranged(_checks.VALUE_OF_TIME,
                          "US dollars per hour: above 0, `routes.value_of_time` is the route "
                          "of least money + value_of_time x hours") = 0.0
    max_extra_time_min: ranged(_checks.EXTRA_MINUTES,
                               "minutes: `routes.within` is the cheapest route at most this "
                               "much slower than the fastest") | None = None
    max_extra_time_pct: ranged(_checks.EXTRA_PERCENT,
                               "percent of the fastest route's time: `routes.within` is the "
                               "cheapest route at most this much slower than the fastest; "
                               "give at most one of max_extra_time_min and "
                               "max_extra_time_pct") | None = None

    @model_validator(mode="after")
    def _one_allowance(self) -> "RouteRequest":
        if self.max_extra_time_min is not None and self.max_extra_time_pct is not None:
            raise PydanticCustomError(
                "one_allowance", "give at most one of max_extra_time_min and "
                                 "max_extra_time_pct")
        return self

    @property
    def asks_for_tradeoffs(self) -> bool:
        """Whether the request asks for a Pareto search (the set, or a route picked from it)."""
        return asks_for_tradeoffs(self.value_of_time, self.max_extra_time_min,
                                  self.max_extra_time_pct, PARETO_OBJECTIVE in self.objectives)


class CalibrateRequest(_Strict):
    """A driving log (the CSV of ``vpcro obd record``, columns in docs/obd.md) and the vehicle
    whose kind and battery it is, and whose factors stay where the log has too little data."""

    log: Annotated[str, Field(min_length=1, max_length=MAX_LOG_CHARS,
                              description="the log's CSV text")]
    base: Union[Annotated[str, Field(min_length=1, max_length=100)], VehicleSpec]
    name: Annotated[str, Field(min_length=1, max_length=100,
                               pattern=r"^[A-Za-z0-9][A-Za-z0-9 _.+-]*$")] | None = None
    log_name: Annotated[str, Field(
        min_length=1, max_length=200, pattern=r"^[^\x00-\x1f\x7f]+$",
        description="the log's file name, for its errors and the vehicle's description "
                    "(default: log)")] | None = None


class CalibrateResponse(BaseModel):
    """The calibrated vehicle, ready to send as ``vehicle`` in ``POST /v1/route``; each
    factor with the data behind it (or why the base's was kept); the vehicle file's text."""

    vehicle: dict[str, Any]
    calibration: dict[str, Any]
    toml: str


def _is_field(part: object) -> bool:
    """Whether a pydantic error location part names a field or an index (not ``body`` or the
    tag of a union member such as ``constrained-str`` or ``VehicleSpec``)."""
    if isinstance(part, int):
        return True
    text = str(part)
    return (text != "body" and text not in {"str", "int", "float", "bool", "list", "dict"}
            and text.isidentifier() and not text[:1].isupper())


def validation_detail(errors: Sequence[Mapping[str, Any]]) -> str:
    """The one line a 422 ``invalid_request`` says for pydantic's ``errors``: the field, then
    what is wrong with it.

    A value that fits no member of a union fails once per member: a member of the value's own
    type says what is wrong (a text too long) where the others only say "not an integer", so
    such an error is preferred, then the deepest.
    """
    if not errors:
        return "body: invalid"
    first = max(errors, key=lambda e: (not str(e.get("type", "")).endswith("_type"),
                                       len(e.get("loc", ()))))
    where = ".".join(str(p) for p in first.get("loc", ()) if _is_field(p)) or "body"
    return f"{where}: {first.get('msg', 'invalid')}"


@dataclass(frozen=True)
class InvalidItem:
    """A batch item that is not a valid route request: answered with its own 422, as
    ``POST /v1/route`` would answer it, while the other items are answered."""

    detail: str


def _item_or_its_error(value: Any, handler: Any) -> RouteRequest | InvalidItem:
    # Validated alone, so that its error is its own (as POST /v1/route would answer it).
    try:
        return RouteRequest.model_validate(value)
    except ValidationError as exc:
        return InvalidItem(validation_detail(exc.errors()))


#: A batch item: a route request, or why it is not one. Any value is an item (the schema says
#: so, beside the route request it should be); one that is not a route request is answered 422.
BatchItemIn = Annotated[Union[RouteRequest, Any], WrapValidator(_item_or_its_error)]


class BatchRequest(_Strict):
    """Route queries, answered in order; an item that is not a valid route request is answered
    with its 422, the others with their results."""

    items: Annotated[list[BatchItemIn], Field(min_length=1, max_length=MAX_BATCH_ITEMS)]


class Snap(BaseModel):
    """Where a query's end was placed on the network."""

    node: int | str
    lon: float
    lat: float
    snapped_m: float | None = Field(description="distance from the given [lon, lat] to the node; "
                                                "null when a node id was given")


class LineString(BaseModel):
    """A route's geometry."""

    type: Literal["LineString"]
    coordinates: list[list[float]]


class TurnOut(BaseModel):
    """One instruction of a route's turn list (``core.turns``)."""

    maneuver: Manoeuvre
    instruction: str = Field(description="the instruction as a sentence")
    street: str = Field(description="the street driven after it, as OSRM's instructions say "
                                    "it: 'Via Norte (EN 14)', a motorway's number 'A 28', "
                                    "'Rua A / Rua B', else its road class 'the motorway link'")
    name: str = Field(description="its names, joined with ' / ' ('' for none)")
    ref: str = Field(description="its road numbers, joined with ' / ' ('' for none)")
    distance_m: float = Field(description="driven from here to the next instruction, exact")
    distance_mi: float
    distance: float = Field(description="distance_m rounded as a driver reads it, in "
                                        "distance_unit")
    distance_unit: Literal["m", "km", "ft", "mi"]
    distance_text: str
    angle_deg: float | None = Field(description="the turn angle, positive to the right")
    exit: int | None = Field(description="the roundabout exit taken")
    location: list[float] | None = Field(description="[lon, lat] of the node it is given at")
    first_segment: int = Field(description="its first segment's position in the route")


class TollStretch(BaseModel):
    """A run of consecutive tolled segments of a route, for a map to mark."""

    segments: list[int] = Field(min_length=2, max_length=2,
                                description="its first and last segment's positions in the "
                                            "route (0-based, inclusive)")
    coordinates: list[int] = Field(min_length=2, max_length=2,
                                   description="its first and last point's positions in the "
                                               "route's geometry coordinates (0-based, "
                                               "inclusive)")


class RouteProperties(BaseModel):
    """A strategy's route and the core's figures for it."""

    objective: RouteObjective
    strategy: str
    vehicle: str
    soc: float
    origin: int | str
    destination: int | str
    nodes: list[int | str]
    distance_mi: float
    time_h: float
    cost_usd: float
    electricity_kwh: float
    gasoline_gal: float
    toll_usd: float = Field(0.0, description="the tolls the route pays, part of cost_usd")
    toll_stretches: list[TollStretch] = Field(
        default_factory=list, description="the route's tolled stretches in driving order; "
                                          "empty without tolls")
    feasible: bool = Field(description="false for a battery electric route that needs more than "
                                       "the usable energy: it is still given, with a message")
    usable_kwh: float
    message: str | None = Field(description="why the route cannot be driven as planned; null "
                                            "when it can")
    switch_to_gasoline_mi: float | None = Field(
        description="where a plug-in hybrid's battery reaches its target SOC, in miles from the "
                    "origin; null when it does not")
    distance_by_traffic_mi: dict[str, float]
    time_by_traffic_h: dict[str, float]
    units: Units | None = None
    turns: list[TurnOut] | None = Field(None, description="the turn list, depart to arrive")


class RouteFeature(BaseModel):
    """A strategy's route as a GeoJSON Feature."""

    type: Literal["Feature"]
    properties: RouteProperties
    geometry: LineString


class ParetoRouteProperties(RouteProperties):
    """A Pareto route's figures, and its place on the set against the fastest route."""

    extra_minutes: float = Field(description="minutes slower than the fastest route")
    saving_usd: float = Field(description="money saved against the fastest route")
    cheapest: bool = Field(description="whether it is the set's cheapest route")
    fastest: bool = Field(description="whether it is the set's fastest route")
    label: str = Field(description='a short label: "+4 min, -$0.31", or "fastest"')


class ParetoFeature(BaseModel):
    """A Pareto route as a GeoJSON Feature."""

    type: Literal["Feature"]
    properties: ParetoRouteProperties
    geometry: LineString


class ValueOfTimeRange(BaseModel):
    """The values of time at which one route of the set is the least generalized cost."""

    from_usd_per_h: float = Field(description="the lowest value of time, in $/h, included")
    to_usd_per_h: float | None = Field(description="the highest, left out; null for no end")
    route: int = Field(description="the route's position in `pareto.routes`")


class ParetoOut(BaseModel):
    """The Pareto set of money against time: every route no other is both cheaper and faster
    than (at most 12, the cheapest and the fastest always among them)."""

    size: int = Field(description="how many Pareto routes the search found")
    thinned: bool = Field(description="whether `routes` holds fewer than all of them")
    truncated: bool = Field(description="whether a node's label cap cut the search: the set "
                                        "may then miss routes")
    feasible: bool = Field(description="false for a battery electric trip with no route "
                                       "within its charge: `routes` is then the least-energy "
                                       "route alone")
    routes: list[ParetoFeature] = Field(description="cheapest first, so time falls along them")
    value_of_time_ranges: list[ValueOfTimeRange] = Field(
        description="for each value of time in [from_usd_per_h, to_usd_per_h), the route of "
                    "least money + value of time x hours (as the library picks it from every "
                    "route found: a slider needs no new request); from 0 up, contiguous")


class Saving(BaseModel):
    """The least-cost route's saving against another strategy's route."""

    saving_usd: float
    saving_pct: float


class RouteResponse(BaseModel):
    """Each strategy's route as GeoJSON, and the least-cost route's saving against the others."""

    origin: Snap
    destination: Snap
    vehicle: dict[str, Any]
    soc: float
    prices: PricesIn
    toll_rate_source: str = Field("", description="where the toll rate comes from")
    routes: dict[str, RouteFeature] = Field(
        description="by objective, and `value_of_time` and `within` where asked for")
    savings: dict[str, Saving]
    value_of_time: float = Field(0.0, description="the request's value of time, $/h")
    pareto: ParetoOut | None = Field(None, description='the Pareto set when "pareto" is among '
                                                       'the objectives, else null')
    attribution: str | None = None


class ErrorBody(BaseModel):
    """Every 4xx answer: a short machine-readable code and a one-line explanation."""

    error: str
    detail: str


class BatchItem(BaseModel):
    """One batch answer: ``result`` or, for a query that failed, ``status`` and ``error``."""

    ok: bool
    result: RouteResponse | None = None
    status: int | None = None
    error: ErrorBody | None = None


class BatchResponse(BaseModel):
    """One answer per batch item, in order."""

    results: list[BatchItem]


class VehiclesResponse(BaseModel):
    """The vehicle library."""

    vehicles: list[dict[str, Any]]


class Health(BaseModel):
    """Liveness, and the network's size."""

    status: Literal["ok"]
    network: str
    nodes: int
    segments: int


class TollRate(BaseModel):
    """The toll rate of requests that give none, and where it comes from."""

    usd_per_mi: float
    source: str


class NetworkMeta(BaseModel):
    """The served network's metadata: its provenance (``name``, ``source``, ``attribution``,
    ``licence``, ``traffic`` and the like, as its file gives them), size and extent."""

    model_config = ConfigDict(extra="allow")

    name: str | None = None
    nodes: int
    segments: int
    bbox: list[float] | None = Field(description="W, S, E, N in WGS84 degrees")
    tolled_segments: int = Field(0, description="how many of its segments are tolled")
    toll_rate: TollRate
