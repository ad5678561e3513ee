"""The report's building blocks: a document is a list of these, whatever it is rendered to."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence


@dataclass(frozen=True)
class Heading:
    """A section heading.

    Attributes
    ----------
    level : int
        1 for the title, 2 for a section, 3 for a subsection.
    text : str
    """

    level: int
    text: str


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of text."""

    text: str


@dataclass(frozen=True)
class Note:
    """A warning the reader must not miss (emphasised)."""

    text: str


@dataclass(frozen=True)
class Missing:
    """What the report would show here, and why it cannot (a muted note)."""

    text: str


@dataclass(frozen=True)
class Bullets:
    """A bulleted list.

    Attributes
    ----------
    items : tuple of str
    """

    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    """A table of text cells (``table`` builds one from lists).

    Attributes
    ----------
    headers : tuple of str
    rows : tuple of tuple of str
        Each as long as ``headers``.
    """

    headers: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Figure:
    """A figure, by its name (``FIGURES``), with its caption.

    Attributes
    ----------
    name : str
    caption : str
    """

    name: str
    caption: str


#: Any block of the document.
Block = Heading | Paragraph | Note | Missing | Bullets | Table | Figure


def table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> Table:
    """A ``Table`` from any sequences.

    Parameters
    ----------
    headers : sequence of str
    rows : iterable of sequence of str

    Returns
    -------
    Table
    """
    return Table(tuple(headers), tuple(tuple(r) for r in rows))
