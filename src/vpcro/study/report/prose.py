"""The report's words: headings, paragraphs, captions and the paper comparison, as templates.

Each template is filled with ``str.format`` by ``document`` (and the figures take their words
about traffic from ``traffic_kind``); nothing here computes a figure.
"""

from __future__ import annotations

import re
from typing import Any

from ..cases import TOLERANCE_TEXT

TITLE = "VPCRO study: {name}"
UNNAMED_NETWORK = "unnamed network"

INTRO = (
    "Least-cost routes (vehicle powertrain connected route optimisation, VPCRO) against the "
    "shortest-distance and the shortest-time routes for every origin-destination pair of the "
    "network and every vehicle, following Qiao and Karabasoglu, \"Vehicle Powertrain Connected "
    "Route Optimization for Conventional, Hybrid and Plug-in Electric Vehicles\", Section 4. "
    "Every route is priced with the same cost model (docs/model.md).")

# --- At a glance: the headline numbers beside the paper's, before anything else

GLANCE_HEADING = "At a glance"
GLANCE_COLUMNS = ("finding", "paper (Shanghai)", "measured here")
GLANCE_KEY = ("Changed: the share of pairs whose least-cost route is strictly cheaper than the "
              "other route. The comparison in full, the figures and the network's provenance "
              "follow.")

# --- Network and provenance

NETWORK_HEADING = "Network and provenance"
SIZE = ("Size: {nodes} nodes, {segments} directed segments, {road_mi} mi of road (each "
        "direction counted)")
TRAFFIC_UNRECORDED = "Traffic: provenance not recorded in the network's metadata"
TRAFFIC_PERIOD = "Traffic period: {name}, {begin} to {end}{description}"
ROAD_BY_CLASS = "Road length by traffic class: {shares}"
NOT_MEASURED = ("The traffic on this network is {kind}, not measured: every result below holds "
                "for this {traffic}, not for observed traffic.")
SCOPE_SAMPLED = ("Study: {pairs} ordered origin-destination pairs per case, from a random sample "
                 "of {origins} origins (seed {seed}).")
SCOPE_ALL = "Study: {pairs} ordered origin-destination pairs per case, from all {origins} origins."

# --- Vehicles and prices

VEHICLES_HEADING = "Vehicles and prices"
PRICES = (
    "Energy prices: electricity ${electricity:g}/kWh, gasoline ${gasoline:g}/US gal. Each "
    "traffic class stands for a drive cycle that fixes its speed: {cycles}. Conversion factors "
    "are given per class as low / average / heavy; those of the shipped vehicle library are the "
    "paper's modelled values (Tables 1-3), not measurements of particular cars.")
CYCLE = "{cls} = {cycle} {mph:g} mph"
TOLLS = (
    "Tolls: ${rate:g} per mile of tolled road (a segment's own toll where the network gives "
    "one), part of every strategy's cost. The paper's study has no tolls.")

DEFINITIONS_HEADING = "Definitions"

# --- Results

CHANGED_HEADING = "Changed routes and savings"
PER_CASE_HEADING = "Results per case"
PER_CASE_KEY = (
    "SD: shortest distance, ST: shortest time. Changed: share of pairs whose least-cost route is "
    "strictly cheaper; savings in percent of the other route's cost, averaged over the changed "
    "pairs.")
MEANS_KEY = ("Mean route per strategy (SD shortest distance, ST shortest time, LC least cost): "
             "length in miles, travel time in minutes, cost in US dollars.")
INFEASIBLE = "Routes infeasible without charging (share of pairs): {cases}."
INFEASIBLE_CASE = "{label} {strategy} {pct:.1f}%"
ALL_FEASIBLE = ("Every route of every case is feasible (no battery electric route needs more "
                "energy than the battery holds).")
TRAFFIC_HEADING = "Traffic composition and travel time"

# --- Money against time

TIME_HEADING = "Money against time"
TIME_COST = (
    "What a saving costs in time: over the pairs whose least-cost route is strictly cheaper than "
    "the shortest-time route, the least-cost route's extra minutes per dollar it saves against "
    "it (quartiles, read off fixed bins 1.2 % wide). A driver who values an hour at $v would "
    "take the least-cost route only where it costs fewer than 60 / v minutes per dollar "
    "saved: 12 minutes at $5/h, 2 minutes at $30/h.")
TIME_COST_COLUMNS = ("case", "pairs changed vs ST", "p25 min/$", "median min/$", "p75 min/$")
LEVELS_NONE = ("The share of routes that change as the value of time rises is not computed: "
               "run the study with --values-of-time (e.g. 0,5,10,20,30).")
LEVELS = (
    "The share of pairs whose route of least generalized cost (money + value of time x hours, "
    "docs/model.md) is strictly cheaper, so weighed, than the shortest-time route, as the value "
    "of time rises. At $0/h it is the least-cost route's share against the shortest-time route, "
    "the paper's comparison (the paper's least-cost routes ignore time: its 45% for the CV and "
    "85% for electrified vehicles are shares at a value of time of $0/h). {reading}")
LEVELS_READING = (
    "Here the {vehicle}'s share falls from {at0:.1f}% at $0/h to {atmax:.1f}% at "
    "${vmax:g}/h: {meaning}")
LEVELS_MOST = ("most of the changed routes save too little to be worth their extra minutes to a "
               "driver who values time at all, so the paper's finding holds for a driver who "
               "counts money alone, and shrinks for one who counts time.")
LEVELS_MANY = ("many of the changed routes stay worth their extra minutes even to a driver who "
               "counts time, so the paper's finding holds beyond a driver who counts money "
               "alone.")
LEVELS_METHOD = (
    "Exact for the conventional, hybrid and battery electric vehicles (one tree per origin on "
    "money + v x time, per-pair searches where a battery electric route runs beyond its "
    "charge). A plug-in hybrid's pairs are decided exactly by bounds where they suffice; the "
    "pairs they leave open are decided by the exact search on a hashed sample of about 1 in "
    "{every} of them, so its shares marked ~ are estimates, exact only between the bounds "
    "given (all open pairs unchanged, all changed).")
LEVELS_EXACT = ("Every share is exact (every open pair of a plug-in hybrid searched).")
LEVELS_COLUMNS_KEY = ("~: estimated from the sample of open pairs, with the exact bounds in "
                      "brackets.")

# --- With and without tolls (the study at another toll rate: ``StudyResult.tolls``)

TOLLS_HEADING = "With and without tolls"
TOLLS_NONE_LABEL = "no tolls"
TOLLS_LABEL = "tolls ${rate:g}/mi"
TOLLS_INTRO = (
    "The same cases on the same network priced at {other} as well as at {main}: {segments} of "
    "its {all_segments} directed segments are tolled, and a tolled segment costs its miles "
    "times the rate (or its own toll where the network gives one) on every strategy's route "
    "that takes it. The rate: ${rate:g} per mile ({source}). The study at {main} is the one "
    "above ({main_scope}); the study at {other} is routed over all pairs from its own "
    "origins ({other_scope}).")
TOLLS_SOURCE_UNKNOWN = "source not recorded"
TOLLS_COLUMNS = ("case", "changed vs SD, {main}", "changed vs SD, {other}",
                 "avg saving vs SD, {main}", "avg saving vs SD, {other}",
                 "changed vs ST, {main}", "changed vs ST, {other}",
                 "avg saving vs ST, {main}", "avg saving vs ST, {other}")
TOLLS_KEY = (
    "Changed: share of pairs whose least-cost route is strictly cheaper than the shortest-"
    "distance (SD) or shortest-time (ST) route, each priced at the same tolls; savings in "
    "percent of the other route's cost, averaged over the changed pairs.")
TOLLS_READING = (
    "At {other} the {vehicle}'s least-cost route is strictly cheaper than the shortest-time "
    "route on {st_other} of the pairs ({st_main} at {main}), saving {save_other} on average "
    "({save_main}); against the shortest-distance route on {sd_other} ({sd_main}).")
TOLLS_FINDINGS = "The paper's directional findings, checked at each toll rate:"
TOLLS_SAME = (
    "Each finding that could be checked comes out the same at both toll rates: on this network "
    "tolls change how many routes change and by how much, but they do not turn the paper's "
    "findings.")
TOLLS_TURN = (
    "Tolls turn the verdict on {names}: on this network the paper's finding does not survive tolls, which its "
    "study did not have.")
TOLLS_LEVELS = (
    "In the value-of-time figure the dashed curves are the study at {other}: at ${vmax:g}/h the "
    "{vehicle}'s share is {other_pct} ({main_pct} at {main}).")
TOLLS_SAMPLED = (
    "The two studies are of different origins (the study at {other} of a sample): a difference "
    "of a point or two between their columns may be the sample's, not the tolls'.")
CAPTION_TOLLS = " Dashed, in the same colour: the same at {other} ({scope})."

# --- Sample trips

SAMPLES_HEADING = "Sample trips"
SAMPLE_HEADINGS = {"cv_hev": "Least-cost routes of different powertrains",
                   "phev_soc": "Least-cost routes at different states of charge"}
SAMPLE_ENDS = "{title}: from node {origin} to node {destination}."
REPRICED = ("Each route priced for each vehicle and state of charge of the sample (a route's own "
            "column repeats its cost above):")
MISSING_CV_HEV = (
    "No pair of this study has a least-cost route for the CV that differs from both the HEV's "
    "least-cost route and the shortest-distance route, so there is no map for this comparison "
    "(sample missing).")
MISSING_SOC_VEHICLE = (
    "No vehicle was studied at more than one state of charge, so there is no map of routes at "
    "different states of charge (sample missing).")
MISSING_SOC_TRIP = (
    "No trip on this network has a {name} least-cost route at {hi:.0%} state of charge that "
    "costs strictly more at {lo:.0%} than the least-cost route at {lo:.0%}, so there is no map "
    "for this comparison (sample missing).")
FIGURE_NOT_DRAWN = "Figure {name} was not drawn."

# --- State of charge

SOC_HEADING = "State of charge"
SOC_STUDY = (
    "For a plug-in vehicle studied at several initial states of charge, the share of pairs whose "
    "least-cost route at the highest state of charge (the reference) costs strictly more at the "
    "lower one than the lower one's own least-cost route: the route must change when the battery "
    "holds less.")
NO_SOC_STUDY = "No vehicle was studied at more than one state of charge."
NO_PLUG_IN_HYBRID = ("No vehicle was studied at more than one state of charge: none of the "
                     "study's vehicles is a plug-in hybrid, the kind the state-of-charge study "
                     "takes when no vehicles are named for it.")
REACH = ("At {soc:.0%} the {vehicle} has {usable:.2f} kWh usable, {lo:.1f}–{hi:.1f} mi on "
         "electricity (by traffic class)")
REACH_TRIPS = ("; its least-cost trips here average {mean:.2f} mi and the longest is "
               "{longest:.2f} mi")
REACH_GASOLINE = ", and {pct:.1f}% of them need gasoline"

# --- The paper

PAPER_HEADING = "The paper's numbers beside the measured ones"
# Many drivers at once: the adoption study (its own folder and report), beside the paper.
ADOPTION_HEADING = "Many drivers at once: the adoption study"
ADOPTION_HOW = (
    "The paper routes one driver at a time on fixed traffic and leaves open what happens when "
    "many drivers follow the same strategy. vpcro's adoption study answers it on a simulated "
    "city: vpcro study adoption --out DIR simulates the traffic at levels of adoption and "
    "writes its own report there (docs/adoption.md), and vpcro study --adoption DIR shows its "
    "levels here.")
PAPER_WHO = {"CV": "CV", "electrified": "electrified vehicles"}
PAPER_VS_DISTANCE = (("changed_pct", "pairs changed"),
                     ("avg_saving_pct", "average saving on changed pairs"),
                     ("max_saving_pct", "maximum saving"))
PAPER_ROW_DISTANCE = "{who}: {what}, against shortest distance"
PAPER_ROW_TIME = "{who}: pairs changed, against shortest time"
PAPER_ROW_SOC = "{vehicle}: pairs whose route changes, SOC {reference} → {soc}"
PAPER_GROUPS = (
    "The paper's electrified vehicles are compared with each electrified case here at its "
    "highest state of charge ({cases}): the range over them, their mean and each value. The "
    "paper gives one number per group (read from its Fig. 4 and text).")
NO_CASES = "none"
TRAFFIC_HERE_KNOWN = "{kind} traffic (see the network's provenance below)"
TRAFFIC_HERE_SOURCE = "traffic from {source}"
TRAFFIC_UNKNOWN_SOURCE = "an unrecorded source"
SAMPLED_ORIGINS = " and only a sample of origins"
# The measured columns when the study was also run at other traffic periods (``periods``).
MEASURED_HERE = "measured (this network)"
MEASURED_COLUMN = "measured, {period}, {scope}"
MEASURED_COLUMN_HERE = "measured (this network), {scope}"
MAIN_UNNAMED = "this study"
PERIOD_SPAN = "{name} {begin}-{end}"
COLUMN_ALL_PAIRS = "all pairs"
COLUMN_SAMPLED = "{origins} sampled origins (seed {seed})"
PAIRS_SAMPLED = "{pairs} pairs per case from {origins} sampled origins (seed {seed})"
PAIRS_ALL = "{pairs} pairs per case from all {origins} origins"
PERIOD_PAIRS = "{period}, {pairs}"
PERIODS_NOTE = (
    "The columns after the first measured one are the same cases on the same network at its "
    "other traffic periods{kind}, each routed over all pairs from its origins: {others}. "
    "The first measured column is the study above: {main}.")
# "What differs from the paper, and why": the paper's directional findings, each checked on the
# numbers of each period. ``{verdict}`` is one of the VERDICTS.
DIFFER_HEADING = "What differs from the paper, and why"
FINDINGS_INTRO = (
    "The paper's directional findings, checked on each traffic period's numbers as the table "
    "rounds them:")
FINDINGS_PERIOD = "{period}: {findings}."
FINDING_SEPARATOR = "; "
VERDICTS = {True: "holds", False: "does not hold", None: "cannot be checked (not studied)"}
FINDING_DISTANCE = (
    "the {cv} changes more routes than the {ev} against the shortest-distance route: {verdict} "
    "({cv} {cv_pct}, {ev} {ev_pct}; paper: CV {paper_cv}, electrified {paper_ev})")
FINDING_TIME = (
    "the {cv} changes fewer routes than the {ev} against the shortest-time route: {verdict} "
    "({cv} {cv_pct}, {ev} {ev_pct}; paper: about {paper_cv} and {paper_ev})")
FINDING_SOC = (
    "the {vehicle} changes more routes as its SOC falls {socs}: {verdict} ({values}; paper: "
    "{paper})")
FINDING_SOC_VALUE = "{pct} at {soc}"
FINDING_NO_CV = "CV"
FINDING_NO_EV = "electrified vehicle"
FINDING_NAMES = {"distance": "the {cv} changing more routes than the {ev} against the "
                             "shortest-distance route",
                 "time": "the {cv} changing fewer routes than the {ev} against the shortest-time "
                         "route",
                 "soc": "the {vehicle} changing more routes as its SOC falls"}
FINDING_NAMES_JOIN = " and "
FINDING_NAMES_COMMA = ", "
SOC_ARROW = " → "
SOC_AND = " and "
FINDINGS_SAME = (
    "Each finding that could be checked comes out the same at every period: on this network "
    "the time of day's traffic does not turn it.")
FINDINGS_VARY = (
    "The verdict differs between periods for {names}: on this network the time of day's "
    "traffic decides it, and the paper measured one period only (one Monday morning).")
PERIODS_WHY = (" The other periods' columns price the same streets with each period's own "
               "{traffic} classes{sampled}.")
PERIODS_SAMPLED = ", on a sample of origins"
PERIODS_KIND = " ({kind} traffic)"
WHY_DIFFER = (
    "Why they may differ: the paper's network is a part of Shanghai with 352 nodes and 615 "
    "segments (61,776 origin-destination pairs), with traffic mapped from Google Maps' "
    "historical data for one Monday morning; this study runs on {nodes} nodes and {segments} "
    "segments with a different street pattern{sampled}, and with {traffic}.{periods} How many "
    "routes change depends strongly on how much cheaper the alternatives in lighter or heavier "
    "traffic are on a given street grid and on how the traffic classes are laid out on it. The "
    "route-choice set differs too: here the least-cost route is the exact optimum over all "
    "routes of the network, and a pair counts as changed only when that route is strictly "
    f"cheaper (relative tolerance {TOLERANCE_TEXT}), so ties are not changes; the paper does "
    "not say how it "
    "treated ties or equal-cost alternatives. Finally, the paper's numbers are rounded (its text "
    "says about 80% and 60% where the figure reads 81% and 58%), and its electrified group pools "
    "several vehicles.")

# --- Figure captions (``{traffic}``: "simulated traffic" or the like; ``{soc_routes}``: whose
# routes the SOC map shows)

SOC_ROUTES = ("the {name}'s least-cost routes starting at {hi:.0%} and at {lo:.0%} state of "
              "charge")
SOC_ROUTES_UNKNOWN = ("the plug-in vehicle's least-cost routes at its highest and lowest state "
                      "of charge")
CAPTIONS = {
    "changed_routes": (
        "Share of origin-destination pairs whose least-cost route is strictly cheaper than the "
        "shortest-distance route (top two panels) and the shortest-time route (bottom two), per "
        "case, in percent of the pairs, the paper's share in grey beside each vehicle's; under "
        "each, the average saving on those pairs (diamonds) and the largest saving (triangles), "
        "in percent of the other route's cost (counterpart of the paper's Fig. 4)."),
    "savings_vs_distance": (
        "Distribution of the least-cost route's saving over the shortest-distance route, on the "
        "pairs where it is strictly cheaper, per case, on a logarithmic axis; n (along the top) "
        "is the number of such pairs (counterpart of Fig. 5a, and of Fig. 9a for the PHEV20 at "
        "several states of charge)."),
    "savings_vs_time": (
        "Distribution of the least-cost route's saving over the shortest-time route, on the "
        "pairs where it is strictly cheaper, per case, on a logarithmic axis (counterpart of "
        "Fig. 5b and Fig. 9b)."),
    "value_of_time": (
        "Share of pairs whose route of least money + value of time x hours is strictly cheaper, "
        "so weighed, than the shortest-time route, against the value of time, one curve per "
        "vehicle at its highest state of charge (hollow points: estimated from a sample of a "
        "plug-in hybrid's open pairs); in grey at $0/h, the paper's shares against the "
        "shortest-time route, whose least-cost routes ignore time."),
    "traffic_composition": (
        "Traffic composition ({traffic}) of the mean route of each strategy per case: the share "
        "of its distance (left) and of its travel time (right) in low, average and heavy "
        "traffic, with the mean route's length and time at the right of each bar (counterpart "
        "of Fig. 8)."),
    "travel_time": (
        "Mean travel time per trip of each strategy per case (top), and how much longer the "
        "least-cost route takes than the shortest-distance and the shortest-time routes "
        "(bottom; labels in percent) (counterpart of Fig. 13)."),
    "map_cv_hev": (
        "A sample trip: the shortest-distance route and the least-cost routes of the CV and the "
        "HEV, over the network around the trip coloured by {traffic} class (where routes share a "
        "road, they are drawn side by side); below, each route's segments in "
        "driving order, coloured by traffic class, with its length, time and cost for its "
        "vehicle (counterpart of Figs. 2, 6 and 7)."),
    "map_phev_soc": (
        "A sample trip: {soc_routes}, over the network around the trip coloured by {traffic} "
        "class (routes that share a road side by side); below, each "
        "route's segments with its length, time and cost (a black tick marks where the battery "
        "is spent) (counterpart of Figs. 10 and 11; the cost table below is Fig. 12's)."),
}


def traffic_kind(traffic: Any) -> str | None:
    """What the network's traffic provenance says its traffic is.

    Parameters
    ----------
    traffic : Any
        The metadata's ``traffic`` text (``NetworkInfo.traffic``).

    Returns
    -------
    str or None
        ``"simulated"`` or ``"modelled"`` when the text says so, else None.
    """
    text = str(traffic or "").lower()
    if "simulat" in text:
        return "simulated"
    if re.search(r"\bmodel+ed\b|\bsynthetic\b", text):
        return "modelled"
    return None


def traffic_word(traffic: Any) -> str:
    """``"simulated traffic"``, ``"modelled traffic"`` or ``"traffic"``, for captions.

    Parameters
    ----------
    traffic : Any
        The metadata's ``traffic`` text.

    Returns
    -------
    str
    """
    kind = traffic_kind(traffic)
    return f"{kind} traffic" if kind else "traffic"


def toll_label(rate: float) -> str:
    """A study's toll rate as a column header or legend reads it: ``"no tolls"``,
    ``"tolls $0.166/mi"``.

    Parameters
    ----------
    rate : float
        $ per tolled mile.

    Returns
    -------
    str
    """
    return TOLLS_LABEL.format(rate=rate) if rate else TOLLS_NONE_LABEL
