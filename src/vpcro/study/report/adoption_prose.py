"""The adoption report's words: headings, paragraphs, captions and its honest limits, as
templates that ``adoption`` fills with ``str.format``; nothing here computes a figure."""

from __future__ import annotations

TITLE = "VPCRO adoption study: {name}"
UNNAMED_NETWORK = "unnamed network"

INTRO = (
    "What happens to the traffic, and to the savings, when a share of the fleet follows vpcro's "
    "least-cost routes. At each adoption level a seeded share of the simulated trips (the same "
    "trips at every level, so a higher level's adopters include a lower one's) drive the "
    "least-cost route for their vehicle and state of charge; the other trips keep the "
    "simulator's fastest routes. The traffic is simulated again with those routes, every "
    "segment re-classed from the simulated speeds exactly as the network's shipped periods "
    "are, the adopters routed again on the new classes (a shrinking share of them moving to "
    "their new least-cost route each time), and so on until they could save next to nothing "
    "more by changing route. Every trip is then priced with the cost model (docs/model.md): money in US "
    "dollars, time from the model's speed per traffic class.")
SCOPE = (
    "Scenario: {scenario}, {trips} trips, simulated {begin} to {end} with SUMO {sumo}; traffic "
    "period {period}; levels {levels} of the trips; seed {seed}; fleet {fleet_source}.")
NOT_MEASURED = (
    "The demand and the traffic here are simulated, not measured: every number below holds for "
    "this model of the city, not for observed traffic.")

GLANCE_HEADING = "At a glance"
GLANCE_COLUMNS = ("level", "adopters", "fleet mean cost", "fleet mean min", "adopters' saving",
                  "one driver's saving", "survives", "heavy km", "segments changed",
                  "beyond the noise floor")
GLANCE_KEY = (
    "Level: the share of the trips that follow least-cost routes. Saving: the adopters' "
    "least-cost routes against their shortest-time routes on the same traffic, in percent of "
    "the shortest-time routes' cost; one driver's: the same trips' saving on the fixed traffic "
    "of level 0 (the paper's setting, one driver at a time); survives: the first over the "
    "second. Segments changed: against level 0's classes. Beyond the noise floor: which of the "
    "level's changes from level 0 (fleet mean time, fleet mean cost, segments changed) are "
    "larger than the simulation's randomness alone makes them (below).")

NOISE_HEADING = "The noise floor"
NOISE = (
    "Level 0's unchanged demand, simulated again with SUMO seed {seed} and re-classed through "
    "the same pivot on the level-0 run, with no adopter at all, puts {changed} segments "
    "({changed_km} km) in another class and moves the fleet's mean trip time by {time} "
    "({time_pct}) and its mean cost by {money} ({money_pct}). That is the simulation's own "
    "randomness: changes smaller than the noise floor are not findings. (It is one draw of "
    "that randomness, not a confidence interval; a level's classes average its simulations, "
    "whose own randomness is smaller, but all share level 0's run.)")
NOISE_LEVEL = (
    "{level}: fleet mean time {time_pct}, mean cost {money_pct}, {changed} segments changed: "
    "{verdict}.")
NOISE_WITHIN = "every change within the noise floor, so not a finding"
NOISE_BEYOND = "beyond the noise floor: {what}"
NOISE_WHAT = {"time": "the time", "money": "the cost", "classes": "the classes"}
NO_NOISE = ("This summary records no noise floor (an older study): how much of the level's "
            "changes the simulation's randomness alone makes is not known.")
NONE_BEYOND = "none"
READING = (
    "At {top} adoption the fleet's mean trip costs {money_top} against {money_base} at {base} "
    "({money_change}) and takes {time_top} min against {time_base} min ({time_change}). {saving}"
    "{heavy_top} km of road is heavy against {heavy_base} km at {base}, and {changed} "
    "segments ({changed_km} km) are in another class than at {base}.")
READING_SAVING = (
    "The adopters save {saving} of their shortest-time routes' cost, where each of them alone "
    "on the fixed traffic would save {fixed}: {survives} of the one-driver saving survives. ")
READING_NO_SAVING = "No level has adopters whose saving could be compared. "
ONE_LEVEL = "The study has one adoption level only, so nothing is compared across levels."

MONEY_HEADING = "Money and time"
MONEY_KEY = (
    "Per level and group: trips, their money and time together, and the mean per trip. "
    "Money in US dollars, time in hours (together) and minutes (mean). Others: the trips that "
    "keep the simulator's fastest routes.")
GROUP_LABELS = {"fleet": "fleet", "adopters": "adopters", "others": "others"}
MONEY_COLUMNS = ("level", "group", "trips", "money (USD)", "mean money (USD)", "time (h)",
                 "mean time (min)")

POWERTRAIN_HEADING = "Per powertrain"
POWERTRAIN_KEY = (
    "Mean money per trip (US dollars) of each vehicle of the fleet mix, for all its trips, its "
    "adopters and the others.")
POWERTRAIN_COLUMNS = ("level", "vehicle", "trips", "fleet mean", "adopters' trips",
                      "adopters' mean", "others' mean")

SAVINGS_HEADING = "How much of the one-driver saving survives"
SAVINGS_COLUMNS = ("level", "adopters", "saving", "saving (%)",
                   "one driver, fixed traffic", "one driver, fixed traffic (%)",
                   "survives")
SAVINGS_KEY = (
    "Saving: the adopters' trips together, in US dollars and in percent of their "
    "shortest-time routes' cost, least cost against shortest time on the level's own traffic; one driver, fixed traffic: the same trips on level 0's traffic, as if each "
    "adopter drove alone. Survives: 100 x saving / one-driver saving (in US dollars).")

CONGESTION_HEADING = "Where congestion moves"
CLASSES_COLUMNS = ("level", "low km", "average km", "heavy km", "segments changed",
                   "heavier", "lighter", "km changed")
CLASSES_KEY = ("Kilometres of directed road in each traffic class (each direction of a two-way "
               "road counted); segments changed: against level 0's classes.")
CHANGED_TOP = "The longest segments that changed class at {level}:"
CHANGED_COLUMNS = ("segment", "from node", "to node", "street", "class at 0%", "class here",
                   "length (m)")
NO_CHANGED = "No segment is in another class at {level} than at {base}."

CONVERGENCE_HEADING = "Convergence"
CONVERGENCE = (
    "Criterion: the {criterion}, at most {tolerance} to stop, after at most {max_iterations} "
    "iterations; damping: {damping}.")
CONVERGENCE_COLUMNS = ("level", "iterations", "relative gap", "converged", "best route changed",
                       "moved", "simulation (s)", "routing (s)")
CONVERGENCE_KEY = (
    "Relative gap: the share of their money the adopters could still save by changing route, "
    "on the traffic their routes made (the residual; the last iteration's). Best route "
    "changed: the share of the adopters whose least-cost route was not their route; moved: "
    "the share that moved to it.")
HISTORY_COLUMNS = ("level", "iteration", "relative gap", "best route changed", "moved")
NOT_CONVERGED = (
    "Not converged within {max_iterations} iterations at {levels}: the last iteration's "
    "routes are reported, and their relative gap says how much the adopters could still save "
    "by changing route.")
ALL_CONVERGED = "Every level converged."
TOTAL_SECONDS = "The whole study took {seconds} s (wall time on the machine it ran on)."

PAPER_HEADING = "Beside the paper"
PAPER_QUOTE = (
    "Qiao and Karabasoglu route one driver at a time on fixed traffic, and leave the question "
    "this study asks open (Section 6, Limitations and future work): \"further research is "
    "needed to determine the additional cost that might be introduced in case many drivers "
    "choose the same strategy for route optimization. This might result in dynamically "
    "changing congestion of certain segments of the traffic network.\" Their conclusion "
    "(Section 5) expects the one-driver savings to add up: \"Given the size of transportation "
    "sector, VPCRO routing system can contribute towards significant cost savings for all "
    "types of vehicles.\"")
PAPER_ANSWER = (
    "Here, on this simulated city: at {low} adoption the adopters keep {survives_low} of the "
    "saving each would have alone, at {top} {survives_top}; the segments whose class changes "
    "number {changed_low} at {low} and {changed_top} at {top}, and the fleet's mean trip "
    "cost changes by {fleet_change} from {base} to {top}. {noise}")
PAPER_NOISE = (
    "Against the simulation's own randomness (the noise floor above): {beyond}{within}")
PAPER_BEYOND = "the changes at {levels} exceed it. "
PAPER_WITHIN = "those at {levels} are within it, and are not findings."
PAPER_ALL_BEYOND = ""
PAPER_NO_BEYOND = "no level's changes exceed it. "
PAPER_NO_ADOPTERS = "No level with adopters was computed, so the question is not answered here."

LIMITS_HEADING = "Honest limits"
LIMITS = (
    "Simulated, not measured: the trips are a synthetic demand, {scenario}, and the traffic is "
    "SUMO's simulation of it; neither is calibrated to counts or speeds observed in the city. "
    "The numbers say what this model of the city does, not what its streets would.",
    "Mesoscopic simulation: SUMO's queue model of each edge (options {sumo_options}), not a "
    "vehicle-by-vehicle one; junction delays and lane changes are approximated.",
    "Re-classing by speed ratio: a segment's class is its mean simulated speed over the period "
    "against its free-flow speed: at least {low_at} low, at least {average_at} average, below "
    "that heavy. For a driver the class is all the cost model knows of a road: it fixes the "
    "drive cycle (low HWFET, average UDDS, heavy NYCC), so the energy per mile and the speed "
    "of every vehicle on it. A segment whose speed crosses a threshold changes the whole "
    "segment's price at once; one that slows but stays in its class costs the same.",
    "The pivot-point method: level 0's simulation is the model's own baseline; each level's "
    "speed ratio per segment is the shipped period's ratio times the simulated speed at that "
    "level over the simulated speed at 0% (bounded to 0-1.5; segments no vehicle used keep "
    "their ratio). So 0% reproduces the shipped classes exactly, and the other levels are "
    "changes against them, the standard pivot-point method of transport modelling; the "
    "simulator's own bias cancels only as far as it is the same at every level.",
    "The fleet mix {fleet_how}: {fleet}. The shares decide whose routes change: a fleet with "
    "more electrified vehicles sends more trips to the roads they prefer.",
    "The other trips keep the simulator's fastest routes at departure (its travel times as "
    "observed so far); no driver changes departure time, mode or destination as the traffic "
    "changes.",
    "Convergence is approximate: the loop stops when the adopters' relative gap is small "
    "(above), a measured closeness to an equilibrium, not a proof of one; the routes are "
    "swapped by successive averages and the speed ratios averaged over the simulations, and "
    "the simulation's randomness (the noise floor) stays in every figure.")
FLEET_ASSUMED = "is assumed, not measured"
FLEET_FILE = "is the user's, from {source}"

PROVENANCE_HEADING = "Network, scenario and fleet"
FLEET_COLUMNS = ("vehicle", "share", "initial SOC")

NO_TRIPS = "no trips"
YES, NO = "yes", "no"

CAPTIONS = {
    "adoption_money_time": (
        "Mean money (US dollars) and mean time (minutes) per trip against the adoption level, "
        "for the whole fleet, the adopters and the others. A group with no trips is not "
        "drawn."),
    "adoption_powertrains": (
        "Mean money per trip (US dollars) of each vehicle of the fleet against the adoption "
        "level: all its trips, its adopters, its others."),
    "adoption_savings": (
        "The adopters' saving against their shortest-time routes (percent of cost) on the "
        "level's traffic, beside the one-driver saving of the same trips on the fixed traffic "
        "of level 0; right, the share of the one-driver saving that survives."),
    "adoption_classes": (
        "Kilometres of road in each traffic class, and the segments whose class differs from "
        "level 0's (heavier or lighter), against the adoption level."),
    "adoption_map": (
        "Where congestion moves: the network in grey, and the segments heavier (red) or "
        "lighter (green) than at 0% adoption, at the highest level and, below, at each "
        "level."),
}

# The adoption study's levels in the main study's report, beside the paper.
BESIDE_PAPER = (
    "The paper's open question, many drivers on the same strategy, as the adoption study of "
    "this network answers it on a simulated city ({scenario}, {trips} trips, seed {seed}): at "
    "each level the adopters' saving on the traffic they make, against the one-driver saving "
    "of the same trips on fixed traffic. {noise} Its own report (report.html beside its "
    "summary.json) has the rest and its limits.")
BESIDE_PAPER_COLUMNS = ("level", "adopters", "adopters' saving", "one driver's saving",
                        "survives", "fleet mean min", "segments changed",
                        "beyond the noise floor", "converged")
