"""The host environment: what the program running a net provides to it.

A registry in the spirit of BehaviorTree.CPP's factory: the host (the controller, a test, a
simulation) registers the event types it posts, the functions and variables guards may use,
and the actions places may start. Validation reports names a net uses that neither the host
nor the net's own ``uses:`` declares; the engine resolves names through it at run time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from petri.expr import BUILTINS, CONTEXT_NAMES
from petri.model import KINDS

if TYPE_CHECKING:
    from petri.records import ActionRun


@dataclass
class ActionImpl:
    """How the host runs an action: ``start(run)`` begins it (and later calls
    ``run.finish(...)``); ``cancel(run)`` stops it when its token leaves the place."""

    start: Callable[[ActionRun], None] | None = None
    cancel: Callable[[ActionRun], None] | None = None
    doc: str = ""


@dataclass
class Environment:
    """Event types, functions, variables and actions a host provides to its nets."""

    events: dict[str, str] = field(default_factory=dict)  #: event type -> description
    functions: dict[str, Callable[..., Any]] = field(default_factory=dict)
    #: name -> value, or a zero-argument callable read once per firing step
    variables: dict[str, Any] = field(default_factory=dict)
    actions: dict[str, ActionImpl] = field(default_factory=dict)
    #: functions called with the :class:`~petri.expr.EvalContext` first (see :meth:`function`)
    contextual: set[str] = field(default_factory=set)

    def event(self, type_: str, doc: str = "") -> Environment:
        """Declare an event type the host may post; returns ``self`` for chaining."""
        self.events[type_] = doc
        return self

    def function(self, name: str, fn: Callable[..., Any] | None = None, *, context: bool = False) -> Any:
        """Register a function for guards; usable as a decorator (``@env.function("f")``).

        With ``context=True`` the function is called as ``fn(ctx, *args)``, ``ctx`` being the
        :class:`~petri.expr.EvalContext` of the evaluation: ``ctx.transition`` and ``ctx.path``
        say which transition (of which net instance) is asking. Its answers are memoised per
        transition within a firing step.
        """
        _check_name(name)

        def register(f: Callable[..., Any]) -> Callable[..., Any]:
            self.functions[name] = f
            if context:
                self.contextual.add(name)
            else:
                self.contextual.discard(name)
            return f

        return register(fn) if fn is not None else register

    def variable(self, name: str, value: Any) -> Environment:
        """Register a variable: a value, or a zero-argument callable (a sensor read)."""
        _check_name(name)
        self.variables[name] = value
        return self

    def action(
        self,
        name: str,
        start: Callable[[ActionRun], None] | None = None,
        cancel: Callable[[ActionRun], None] | None = None,
        doc: str = "",
    ) -> Environment:
        """Register an action. Without ``start`` it is declared only: it runs until someone
        calls ``run.finish(...)`` on the :class:`~petri.records.ActionRun` observers receive."""
        self.actions[name] = ActionImpl(start, cancel, doc)
        return self

    def names(self, kind: str) -> set[str]:
        """The names of one kind (``events``, ``functions``, ``variables``, ``actions``)."""
        if kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}; expected one of {KINDS}")
        return set(getattr(self, kind))


def _check_name(name: str) -> None:
    if not name.isidentifier() or name.startswith("_"):
        raise ValueError(f"{name!r} is not a valid name for expressions")
    if name in BUILTINS or name in CONTEXT_NAMES:
        raise ValueError(f"{name!r} is reserved by the expression language")
