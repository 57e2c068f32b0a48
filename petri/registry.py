"""A named plugin registry: classes register under a name and are created by it.

In the spirit of BehaviorTree.CPP's ``BehaviorTreeFactory``: plugins register with the
factory, the host creates them by name, and a schema of everything creatable is generated from
the factory. One :class:`Registry` knows nothing of what it holds; petricell's skills and
classifiers are two instances of it with the same verbs::

    SHAPES = Registry("shape", Shape, group="my_app.shapes", builtins={"box": "my_app.box:Box"})

    @SHAPES.register                     # name from the class's ``kind``
    class Circle(Shape):
        kind = "circle"

    SHAPES.register("square", Square)    # or as a call, naming it
    SHAPES.names()                       # ['box', 'circle', 'square', ...entry points]
    SHAPES.create("circle", radius=2.0)  # Circle(radius=2.0)

A name comes from one of three places, and only one (the same name twice is an error):

* an in-process registration, :meth:`Registry.register`;
* a built-in ``"module:Class"`` string, imported on first use, so that a registry whose
  members need heavy libraries (torch) costs nothing until one of those is asked for;
* an entry point of the registry's ``group`` in an installed distribution (the entry point's
  name is the member's name, its object the class), also loaded on first use.

Every class handed out carries its name in the attribute ``kind``.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import threading
from collections.abc import Callable, Mapping
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Generic, TypeVar, overload

T = TypeVar("T")
C = TypeVar("C", bound=type)

#: The class attribute holding a member's name.
NAME_ATTR = "kind"

_BUILTIN = "built-in"
_ENTRY_POINT = "entry point"
_REGISTERED = "registered"


class RegistryError(Exception):
    """A member that cannot be registered, loaded or created."""


class UnknownNameError(RegistryError, KeyError):
    """No member has the name asked for."""

    def __str__(self) -> str:  # KeyError quotes its message; ours is a sentence
        return str(self.args[0]) if self.args else ""


class DuplicateNameError(RegistryError, ValueError):
    """Two different classes claim the same name."""


def _describe(cls: type) -> dict[str, Any]:
    doc = (cls.__doc__ or "").strip()
    return {"description": doc.splitlines()[0] if doc else ""}


class Registry(Generic[T]):
    """Classes derived from ``base``, by name.

    ``what`` names a member in messages (``"unknown skill type 'x'"``). ``group`` is the
    entry-point group searched for third-party members (``None``: none). ``builtins`` maps names
    to ``"module:Class"`` strings imported on first use. ``error``, ``unknown`` and
    ``duplicate`` are the exception classes raised (each constructed from one message), so a
    package keeps its own error types. ``describe`` gives the schema entry of one class
    (default: the first line of its docstring).
    """

    def __init__(
        self,
        what: str,
        base: type[T],
        *,
        group: str | None = None,
        builtins: Mapping[str, str] | None = None,
        error: type[Exception] = RegistryError,
        unknown: type[Exception] = UnknownNameError,
        duplicate: type[Exception] = DuplicateNameError,
        describe: Callable[[type[T]], dict[str, Any]] = _describe,
    ) -> None:
        self.what = what
        self.base = base
        self.group = group
        self._builtins = dict(builtins or {})
        self._error = error
        self._unknown = unknown
        self._duplicate = duplicate
        self._describe = describe
        self._classes: dict[str, type[T]] = {}
        self._origin: dict[str, str] = {}
        self._entry_points: dict[str, list[EntryPoint]] | None = None
        # Guards run in bus callbacks; two first uses at once must not import twice.
        self._lock = threading.RLock()

    def __repr__(self) -> str:
        return f"Registry({self.what!r}, {self.base.__name__}, group={self.group!r})"

    # -- registering ------------------------------------------------------------------------

    @overload
    def register(self, target: C, /) -> C: ...
    @overload
    def register(self, target: str, /) -> Callable[[C], C]: ...
    @overload
    def register(self, target: str, cls: C, /) -> C: ...

    def register(self, target: Any, cls: Any = None, /) -> Any:
        """Register a class; returns it, so it also works as a class decorator.

        ``@reg.register`` and ``reg.register(Cls)`` use the class's own ``kind``;
        ``@reg.register("name")`` and ``reg.register("name", Cls)`` name it (and set ``kind``;
        a class that declares another ``kind`` is refused). Registering a class under a name
        another class holds raises the ``duplicate`` error; registering it again is a no-op.
        """
        if isinstance(target, str):
            name = target
            if cls is None:
                return lambda c: self._add(name, c, _REGISTERED)
            return self._add(name, cls, _REGISTERED)
        if cls is not None:
            raise TypeError("register(name, cls): the name comes first")
        return self._add(None, target, _REGISTERED)

    def unregister(self, name: str) -> None:
        """Forget an in-process registration (a test's, a reloaded plugin's); others stay."""
        with self._lock:
            if self._origin.get(name) == _REGISTERED:
                del self._classes[name]
                del self._origin[name]

    def _add(self, name: str | None, cls: Any, origin: str) -> Any:
        label = repr(name) if name else getattr(cls, "__name__", repr(cls))
        if not (inspect.isclass(cls) and issubclass(cls, self.base)):
            raise self._error(f"{self.what} {label}: {cls!r} is not a {self.base.__name__} subclass")
        declared = cls.__dict__.get(NAME_ATTR) or None  # its own, not one inherited
        if name is None:
            if declared is None:
                raise self._error(f"{self.what} class {cls.__name__} declares no {NAME_ATTR}; "
                                  f"set {NAME_ATTR} = '...' or register it under a name")
            name = declared
        if not isinstance(name, str) or not name:
            raise self._error(f"{self.what} class {cls.__name__}: name {name!r} is not a non-empty string")
        with self._lock:
            held = self._classes.get(name)
            if held is cls:
                return cls
            if held is not None:
                raise self._duplicate(self._taken(name, f"{self._origin[name]} class {_path(held)}", cls))
            if origin == _REGISTERED:
                if name in self._builtins:
                    raise self._duplicate(self._taken(name, f"built-in {self._builtins[name]}", cls))
                eps = self._discovered().get(name)
                if eps:
                    raise self._duplicate(self._taken(name, _ep_label(eps[0]), cls))
            if declared is not None and declared != name:
                raise self._error(f"{self.what} {name!r}: class {cls.__name__} declares {NAME_ATTR} {declared!r}")
            setattr(cls, NAME_ATTR, name)
            self._classes[name] = cls
            self._origin[name] = origin
        return cls

    def _taken(self, name: str, holder: str, cls: type) -> str:
        return f"{self.what} name {name!r} is already taken (by {holder}); cannot register {_path(cls)}"

    # -- looking up -------------------------------------------------------------------------

    def names(self) -> list[str]:
        """Every name, sorted: registered, built-in and from entry points (none is imported)."""
        with self._lock:
            return sorted({*self._classes, *self._builtins, *self._discovered()})

    def __contains__(self, name: object) -> bool:
        with self._lock:
            return isinstance(name, str) and (
                name in self._classes or name in self._builtins or name in self._discovered()
            )

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def get(self, name: str) -> type[T]:
        """The class named ``name``, importing it on first use.

        Raises the ``unknown`` error (with the closest name, if one is close) for a name no
        member has, the ``duplicate`` error for a name two sources claim, and the ``error``
        class for a member that fails to import or is not a subclass of ``base``.
        """
        with self._lock:
            cls = self._classes.get(name)
            if cls is not None:
                return cls
            eps = self._discovered().get(name, [])
            if name in self._builtins:
                if eps:
                    raise self._duplicate(
                        f"{self.what} name {name!r} is built in ({self._builtins[name]}) and also "
                        f"claimed by {_ep_label(eps[0])}; rename the entry point"
                    )
                return self._add(name, self._import(name, self._builtins[name]), _BUILTIN)
            if not eps:
                raise self._unknown(self._unknown_message(name))
            if len(eps) > 1:
                raise self._duplicate(
                    f"{self.what} name {name!r} is claimed by {len(eps)} entry points: "
                    + ", ".join(_ep_label(ep) for ep in eps)
                )
            ep = eps[0]
            try:
                obj = ep.load()
            except Exception as exc:
                raise self._error(f"{self.what} {name!r} (entry point {ep.value}) failed to load: {exc}") from exc
            return self._add(name, obj, _ENTRY_POINT)

    def _import(self, name: str, spec: str) -> Any:
        module, _, attr = spec.partition(":")
        try:
            return getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise self._error(f"{self.what} {name!r} (built-in {spec}) failed to load: {exc}") from exc

    def _unknown_message(self, name: str) -> str:
        known = self.names()
        close = difflib.get_close_matches(name, known, n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        return f"unknown {self.what} type {name!r} ({hint}known: {', '.join(known) or 'none'})"

    # -- creating ---------------------------------------------------------------------------

    def create(self, name: str, /, *args: Any, **params: Any) -> T:
        """A new instance of the class named ``name``: ``cls(*args, **params)``.

        A keyword the class's constructor does not take raises the ``error`` class naming it,
        the closest accepted one and the full list, before the constructor runs.
        """
        cls = self.get(name)
        accepted = _keywords(cls)
        if accepted is not None:
            unknown = sorted(set(params) - set(accepted))
            if unknown:
                close = difflib.get_close_matches(unknown[0], accepted, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise self._error(f"{name}: unknown parameter(s) {unknown}{hint}; parameters are {accepted}")
        return cls(*args, **params)

    def schema(self) -> dict[str, Any]:
        """The schema entry of every member, by name (this imports every member)."""
        return {name: self._describe(self.get(name)) for name in self.names()}

    # -- entry points -----------------------------------------------------------------------

    def refresh(self) -> None:
        """Re-read entry points (after installing or removing a plugin in a running process).

        Classes loaded from entry points are forgotten; registered and built-in ones stay.
        """
        with self._lock:
            self._entry_points = None
            for name in [n for n, o in self._origin.items() if o == _ENTRY_POINT]:
                del self._classes[name]
                del self._origin[name]

    def _discovered(self) -> dict[str, list[EntryPoint]]:
        if self._entry_points is None:
            found: dict[str, list[EntryPoint]] = {}
            if self.group is not None:
                for ep in entry_points(group=self.group):
                    same = found.setdefault(ep.name, [])
                    if all(e.value != ep.value for e in same):
                        same.append(ep)
            self._entry_points = found
        return self._entry_points


def _path(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _ep_label(ep: EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    where = f" of distribution {dist.name}" if dist is not None else ""
    return f"entry point {ep.value}{where}"


def _keywords(cls: type) -> list[str] | None:
    """The keyword parameters ``cls(...)`` takes, or ``None`` if it takes any (``**kwargs``)."""
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return None
    names = []
    for p in sig.parameters.values():
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            return None
        if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY):
            names.append(p.name)
    return names
