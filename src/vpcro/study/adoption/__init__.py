"""The adoption study: what congestion and the savings become when a share of the fleet follows
vpcro's least-cost routes.

For each adoption level, the trips of a SUMO scenario tied to the network (``scenario``) get a
vehicle by the fleet mix and a seeded rank of adoption (``fleet``); the adopters follow vpcro's
least-cost routes, SUMO simulates the traffic (``simulate``), the segments are re-classed from the
simulated speeds and the adopters routed again until the routes settle (``loop``); every trip is
then priced (``summary``). :func:`run_adoption_study` does it all into an output folder:
``summary.json`` and the checkpoints ``levels/<L>/iter-<k>/`` that a rerun of the same study
takes up.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

from ..._io import atomic_write_text, close_output_folder, open_output_folder
from ...core.network import Network
from ...formats.network_files import load_network
from .fleet import DEFAULT_FLEET_SOC, Fleet, FleetShare, default_fleet, draw, load_fleet
from .loop import (
    DEFAULT_LEVELS,
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_TOLERANCE,
    AdoptionOptions,
    Callbacks,
    default_jobs,
    parse_levels,
    run_levels,
)
from .summary import build_summary
from .scenario import Scenario, load_scenario, scenario_network

#: What the output folder's marker calls it.
KIND = "adoption study"
SUMMARY = "summary.json"
#: The shipped scenario, in the package's data.
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "data" / "porto-sumo"

__all__ = ["DEFAULT_FLEET_SOC", "DEFAULT_LEVELS", "DEFAULT_MAX_ITERATIONS", "DEFAULT_SCENARIO",
           "DEFAULT_TOLERANCE", "KIND", "SUMMARY", "AdoptionOptions", "Callbacks", "Fleet",
           "FleetShare", "Scenario", "default_fleet", "default_jobs", "draw", "load_fleet",
           "load_scenario", "finish_study", "open_study", "parse_levels", "run_adoption_study",
           "scenario_network"]


def study_identity(net_path: Path, scenario: Scenario, options: AdoptionOptions
                   ) -> dict[str, str]:
    """The output folder's identity: the inputs its checkpoints depend on (not the levels)."""
    # The network by its content (checked against the scenario's): a moved copy is the same.
    doc = {"network": scenario.network_sha256, "scenario": scenario.digest,
           "fleet": options.fleet.key(), "seed": options.seed,
           "period": options.period or scenario.period, "prices": repr(options.prices)}
    key = hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
    return {"key": key, "about": f"the adoption study of {Path(net_path).name} with "
                                 f"{scenario.name} (seed {options.seed})"}


def open_study(scenario_folder: str | Path, network: str | Path | None,
               options: AdoptionOptions) -> tuple[Scenario, Path, Network]:
    """The scenario, the network file it is tied to and the network at the study's period.

    Raises
    ------
    VpcroError
        One line for a missing or damaged scenario, a network of another content, or a
        period the network does not have.
    """
    scenario = load_scenario(scenario_folder)
    net_path = scenario_network(scenario, network)
    net = load_network(net_path, period=options.period or scenario.period)
    return scenario, net_path, net


def run_adoption_study(scenario: Scenario, net_path: Path, net: Network, out: str | Path,
                       options: AdoptionOptions, *, callbacks: Callbacks | None = None,
                       force: bool = False, jobs: int = 1) -> tuple[Path, dict[str, Any]]:
    """Run the adoption study into ``out`` and write its ``summary.json``.

    Parameters
    ----------
    scenario, net_path, net
        From :func:`open_study`.
    out
        The output folder: new, empty, or one vpcro wrote (a study of other inputs only with
        ``force``); its checkpoints are taken up.
    options, callbacks, jobs
        As for ``loop.run_levels`` (``jobs``: processes to run the levels in; the summary and
        the checkpoints are the same whatever it is, but for their seconds).

    Returns
    -------
    tuple of (Path, dict)
        The folder and the summary.
    """
    identity = study_identity(net_path, scenario, options)
    folder = open_output_folder(out, kind=KIND, inputs=(net_path, scenario.folder),
                                identity=identity, force=force)
    t_start = time.perf_counter()
    callbacks = callbacks or Callbacks()
    study, results, noise = run_levels(net, net_path, scenario, folder, options, callbacks,
                                       jobs=jobs)
    summary = build_summary(study, results, callbacks, t_start, noise)
    atomic_write_text(folder / SUMMARY, [json.dumps(summary, indent=1) + "\n"])
    return folder, summary


def finish_study(folder: Path, scenario: Scenario, net_path: Path,
                 options: AdoptionOptions) -> None:
    """Record what the folder holds (after the report, when one is written)."""
    close_output_folder(folder, kind=KIND, identity=study_identity(net_path, scenario, options))
