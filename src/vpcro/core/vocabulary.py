"""The words every layer shares, each defined once: objectives, strategy labels, provenance keys.

The CLI's choices, the service's schemas, the study's columns and the report's captions all
derive from these; nothing else spells them out.
"""

from __future__ import annotations

from typing import Any, Mapping

from .._checks import shown
from .._errors import VpcroError

#: The three routing objectives, in the order every output lists them.
OBJECTIVES: tuple[str, ...] = ("distance", "time", "cost")

#: The pseudo-objective that asks for every strategy's route side by side.
ALL = "all"

#: What a user may ask for where several strategies can be compared (CLI, batch).
OBJECTIVE_CHOICES: tuple[str, ...] = (*OBJECTIVES, ALL)

#: What ``vpcro route`` and a batch row without an objective ask for: the least-cost route
#: beside the shortest and fastest, which is what the tool is for (and what the service's
#: ``objectives`` default to); one strategy alone is a choice.
DEFAULT_OBJECTIVE = ALL

#: Each objective's name as a strategy, in prose and tables.
STRATEGY_LABELS: Mapping[str, str] = {"distance": "shortest distance", "time": "shortest time",
                                      "cost": "least cost"}

#: The network metadata that says where the data came from and under what licence; every
#: output that shows a network or a route on it carries those of these keys the network has
#: (``period``: the traffic period it was loaded with, for a network that has periods).
PROVENANCE_KEYS: tuple[str, ...] = ("name", "description", "source", "attribution", "licence",
                                    "traffic", "period")


def check_objective(objective: object, *, allow_all: bool = False) -> str:
    """Check an objective.

    Parameters
    ----------
    objective
        The value to check.
    allow_all
        Whether ``ALL`` is a choice too.

    Returns
    -------
    str
        ``objective``, one of ``OBJECTIVES`` (or ``ALL``).

    Raises
    ------
    VpcroError
        For anything else, naming the choices.
    """
    choices = OBJECTIVE_CHOICES if allow_all else OBJECTIVES
    if objective not in choices:
        raise VpcroError(f"unknown objective {shown(objective)} (expected one of "
                         f"{', '.join(choices)})")
    return str(objective)


def objectives_of(choice: str) -> tuple[str, ...]:
    """The objectives a choice stands for.

    Parameters
    ----------
    choice
        One of ``OBJECTIVE_CHOICES``.

    Returns
    -------
    tuple of str
        ``OBJECTIVES`` for ``ALL``, else the one objective.

    Raises
    ------
    VpcroError
        For anything else.
    """
    return OBJECTIVES if check_objective(choice, allow_all=True) == ALL else (choice,)


def provenance(metadata: Mapping[str, Any],
               keys: tuple[str, ...] = PROVENANCE_KEYS) -> dict[str, Any]:
    """A network's provenance fields.

    Parameters
    ----------
    metadata
        The network's metadata.
    keys
        Which fields.

    Returns
    -------
    dict
        Those of ``keys`` that ``metadata`` has, in ``keys``' order.
    """
    return {k: metadata[k] for k in keys if k in metadata}
