"""The net model: places, arcs, transitions, nets.

These are plain data; source positions are not part of their equality, so a net read
from a file equals the same net written elsewhere. Loading (YAML, PNML) builds them, the engine executes them and the
analysis explores them; none of that lives here. Every element may carry the source
position it was read from, so that validation can say ``FILE:LINE:COL``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

#: the kinds of host names a net may rely on (``Net.uses``), which an
#: :class:`~petri.env.Environment` provides
KINDS = ("events", "functions", "variables", "actions")


@dataclass(frozen=True)
class SourcePos:
    """Where an element was written: file, 1-based line and column."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


class ArcKind(StrEnum):
    """How an arc connects a place to a transition."""

    NORMAL = "normal"  #: consumes ``weight`` tokens (input) or produces them (output)
    INHIBITOR = "inhibitor"  #: the transition is enabled only while the place holds < weight tokens
    READ = "read"  #: the place must hold >= weight tokens, which are not consumed


@dataclass
class Arc:
    """An arc between a place and a transition."""

    place: str
    weight: int = 1
    kind: ArcKind = ArcKind.NORMAL
    pos: SourcePos | None = field(default=None, compare=False)


@dataclass
class Action:
    """A named activity a place starts when a token arrives and cancels when it leaves.

    ``name`` is resolved by the host (the controller binds it to a skill); ``params`` are
    passed to it. Parameter values that are strings starting with ``=`` are expressions,
    evaluated against the arriving token when the action starts.
    """

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    pos: SourcePos | None = field(default=None, compare=False)


@dataclass
class Place:
    """A place of a net."""

    id: str
    name: str | None = None
    #: the initial tokens; each is a dict of token data (``{}`` is a black token)
    initial: list[dict[str, Any]] = field(default_factory=list)
    capacity: int | None = None
    action: Action | None = None
    #: id of a net this place runs; its final outcome becomes the parent's event
    subnet: str | None = None
    #: outcome name: a token arriving here ends the net with this outcome
    final: str | None = None
    pos: SourcePos | None = field(default=None, compare=False)
    #: where each key's value was written (``action``, ``subnet``...), for validation
    key_pos: dict[str, SourcePos] = field(default_factory=dict, compare=False, repr=False)

    @property
    def initial_count(self) -> int:
        """Number of initial tokens."""
        return len(self.initial)


@dataclass
class Transition:
    """A transition of a net."""

    id: str
    name: str | None = None
    inputs: list[Arc] = field(default_factory=list)  #: NORMAL arcs, consumed
    outputs: list[Arc] = field(default_factory=list)  #: NORMAL arcs, produced
    inhibitors: list[Arc] = field(default_factory=list)
    reads: list[Arc] = field(default_factory=list)
    #: event type that triggers it (``skill.done``, ``contact``...); None: fires when enabled
    on: str | None = None
    #: guard expression source; None: always true
    guard: str | None = None
    #: seconds since it became enabled after which it fires (a timeout)
    after: float | None = None
    priority: int = 0
    #: token data set on the produced tokens: field name -> expression source
    bindings: dict[str, str] = field(default_factory=dict)
    #: where each key's value was written (``guard``, ``on``, ``set.try``...), for validation
    key_pos: dict[str, SourcePos] = field(default_factory=dict, compare=False, repr=False)
    pos: SourcePos | None = field(default=None, compare=False)


@dataclass
class Net:
    """A place/transition net with optional extensions (guards, events, data, subnets).

    ``places`` and ``transitions`` keep declaration order, which the firing rule uses to break
    ties between transitions of equal priority.
    """

    id: str
    places: dict[str, Place] = field(default_factory=dict)
    transitions: dict[str, Transition] = field(default_factory=dict)
    #: nets this one may run from its places (``Place.subnet``), by id
    subnets: dict[str, Net] = field(default_factory=dict)
    #: names of host things the net relies on, by kind (one of :data:`KINDS`);
    #: validation accepts these besides the host's own
    uses: dict[str, list[str]] = field(default_factory=dict)
    source: str | None = field(default=None, compare=False)  #: the file it was loaded from
    pos: SourcePos | None = field(default=None, compare=False)
    key_pos: dict[str, SourcePos] = field(default_factory=dict, compare=False, repr=False)

    def initial_marking(self) -> dict[str, int]:
        """Token counts of the initial marking, by place id (places with tokens only)."""
        return {p.id: p.initial_count for p in self.places.values() if p.initial}
