"""Imports point one way and form no cycle: the module graph, read with ``ast``.

Every ``.py`` file of the packages below is parsed (never imported) and each import becomes an
arrow from its module to one of ours:

- ``import a.b``, ``from a.b import c`` (to ``a.b.c`` when that is a module, else to ``a.b``),
  relative imports, and ``importlib.import_module("a.b")`` with a literal name;
- imports anywhere in the file count, including inside functions: a function-level import
  is still a dependency, and two modules that import each other lazily are still a cycle that
  only the import order keeps from breaking;
- imports under ``if TYPE_CHECKING:`` count for the layering rules (a type is a dependency of
  the design) but not for cycles (they never run);
- the implicit import of a package's ``__init__`` by its submodules is not an arrow (else
  every package whose ``__init__`` re-exports its modules would be a cycle); an explicit
  ``import petri`` or ``from petri import load`` inside ``petri/`` is.

The test fails on (a) any import cycle, printed as the cycle with the line of each import, and
(b) any arrow the layering rules below forbid.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("petri", "bus", "controller", "skills", "classifiers", "sim", "experiments")

# -- the layering rules ------------------------------------------------------------------------
#
# Source prefix -> (may import, may not import). The longest matching source prefix applies; a
# target is allowed when it matches an allowed prefix and no forbidden one. Why:
#
# - petri is a Petri-net library and bus the wire protocol: both stand alone, so a driver or
#   another tool can use them without the rest of petricell.
# - skills command arms over the bus; classifiers are pure models. Neither may know the
#   controller that hosts them, nor the sim. Both may use the generic plugin registry in petri
#   (petri.registry) and nothing else of petri; classifiers also write their model directories
#   and datasets with petri's generic durable writes (petri.durable: temp file, fsync, rename),
#   the one helper every writer of the project shares.
#   They read model directories and datasets through petri's loading limits (petri.limits:
#   size limits, regular files only, bounded JSON), the one limit table every loader shares.
# - sim is its own process speaking the bus protocol; it shares only bus with the controller.
# - controller is the runtime: it uses petri, bus, skills and classifiers, starts sim as a
#   process and never imports it, and knows nothing of the CLI or the paper experiments that
#   sit on top of it.
# - controller.cli is the command line: on top of the controller, and it may offer the
#   experiments as commands.
# - experiments are campaigns and the paper report, written against the controller's public
#   API (never the CLI) and, like the controller, never importing the sim.
ANY_OF_OURS = PACKAGES
RULES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "petri": (("petri",), ()),
    "bus": (("bus",), ()),
    "skills": (("skills", "bus", "petri.registry"), ()),
    "classifiers": (("classifiers", "petri.registry", "petri.durable", "petri.limits"), ()),
    "sim": (("sim", "bus"), ()),
    "controller": (("controller", "petri", "bus", "skills", "classifiers"), ("controller.cli",)),
    "controller.cli": (("controller", "petri", "bus", "skills", "classifiers", "experiments"), ()),
    "experiments": (("experiments", "controller", "petri", "bus", "skills", "classifiers"), ("controller.cli",)),
}

# Cycles that exist today in modules this test's author does not own; each entry is the set of
# modules of one strongly connected component. The test fails if such a cycle grows, and if it
# is gone (so the entry is deleted with the fix).
KNOWN_CYCLES: list[frozenset[str]] = [
]


@dataclass(frozen=True)
class Arrow:
    source: str
    target: str
    file: str
    line: int
    type_only: bool  #: under ``if TYPE_CHECKING:``

    def where(self) -> str:
        return f"{self.file}:{self.line}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if "__pycache__" not in path.parts:
                out[_module_name(path)] = path
    return out


MODULES = _modules()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _ours(name: str) -> str | None:
    """The module of ours that importing ``name`` loads (its longest existing prefix)."""
    parts = name.split(".")
    if parts[0] not in PACKAGES:
        return None
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in MODULES:
            return candidate
    return None


class _Collector(ast.NodeVisitor):
    def __init__(self, module: str, path: Path) -> None:
        self.module = module
        self.is_package = path.name == "__init__.py"
        self.file = path.relative_to(ROOT).as_posix()
        self.type_only = 0
        self.arrows: list[Arrow] = []

    def add(self, name: str, node: ast.AST) -> None:
        target = _ours(name)
        if target is not None and target != self.module:
            self.arrows.append(Arrow(self.module, target, self.file, node.lineno, self.type_only > 0))

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            self.type_only += 1
            for child in node.body:
                self.visit(child)
            self.type_only -= 1
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self.add(alias.name, node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            package = self.module.split(".")
            if not self.is_package:
                package.pop()
            package = package[: len(package) - (node.level - 1)]
            base = ".".join([*package, *([node.module] if node.module else [])])
        else:
            base = node.module or ""
        for alias in node.names:
            sub = f"{base}.{alias.name}"
            self.add(sub if sub in MODULES else base, node)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
        if name in ("import_module", "__import__") and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                self.add(arg.value, node)
        self.generic_visit(node)


def _arrows() -> list[Arrow]:
    arrows = []
    for module, path in MODULES.items():
        collector = _Collector(module, path)
        collector.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
        arrows += collector.arrows
    return arrows


ARROWS = _arrows()


# -- cycles ----------------------------------------------------------------------------------


def _components(edges: dict[str, set[str]]) -> list[set[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[set[str]] = []
    counter = 0
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = set()
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        comp.add(member)
                        if member == node:
                            break
                    if len(comp) > 1:
                        out.append(comp)
    return out


def _a_cycle(comp: set[str], edges: dict[str, set[str]]) -> list[str]:
    """One shortest cycle through the first module of ``comp``: [m0, m1, ..., m0]."""
    start = min(comp)
    parent: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for node in frontier:
            for child in sorted(edges[node] & comp):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(parent[path[-1]])
                    return [*reversed(path), start]
                if child not in parent:
                    parent[child] = node
                    nxt.append(child)
        frontier = nxt
    raise AssertionError(f"no cycle through {start}")


def _runtime_edges(arrows: list[Arrow]) -> tuple[dict[str, set[str]], dict[tuple[str, str], Arrow]]:
    edges: dict[str, set[str]] = defaultdict(set)
    first: dict[tuple[str, str], Arrow] = {}
    for a in arrows:
        if a.type_only:
            continue
        edges[a.source].add(a.target)
        edges.setdefault(a.target, set())
        first.setdefault((a.source, a.target), a)
    return edges, first


def _describe(cycle: list[str], first: dict[tuple[str, str], Arrow]) -> str:
    steps = [f"{a} -> {b} ({first[(a, b)].where()})" for a, b in pairwise(cycle)]
    return "cycle: " + ", ".join(steps)


def cycles(arrows: list[Arrow]) -> list[tuple[frozenset[str], str]]:
    """Every import cycle: its modules and a readable cycle through them."""
    edges, first = _runtime_edges(arrows)
    return [(frozenset(c), _describe(_a_cycle(c, edges), first)) for c in _components(edges)]


def test_the_graph_is_read() -> None:
    assert len(MODULES) > 100 and len(ARROWS) > 200
    targets = {(a.source, a.target) for a in ARROWS}
    assert ("petri", "petri.engine") in targets  # a package's __init__
    assert ("petri.files", "petri.pnml") in targets  # inside a function
    assert ("petri.env", "petri.records") in targets  # under TYPE_CHECKING


def test_no_import_cycles() -> None:
    found = cycles(ARROWS)
    unknown = [text for comp, text in found if comp not in KNOWN_CYCLES]
    assert not unknown, "import cycles:\n" + "\n".join(unknown)


def test_known_cycles_still_exist() -> None:
    found = {comp for comp, _text in cycles(ARROWS)}
    gone = [sorted(c) for c in KNOWN_CYCLES if c not in found]
    assert not gone, f"these cycles are gone or changed: update KNOWN_CYCLES in {__file__}: {gone}"


# -- layering --------------------------------------------------------------------------------


def _rule(source: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    parts = source.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in RULES:
            return RULES[prefix]
    raise AssertionError(f"no layering rule for {source}")


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def violations(arrows: list[Arrow]) -> list[str]:
    """Every arrow the rules forbid, ``FILE:LINE: source -> target``."""
    out = []
    for a in arrows:
        allowed, forbidden = _rule(a.source)
        ok = any(_under(a.target, p) for p in allowed) and not any(_under(a.target, p) for p in forbidden)
        if not ok:
            kind = " (type-checking only)" if a.type_only else ""
            out.append(f"{a.where()}: {a.source} -> {a.target}{kind}")
    return out


def test_imports_follow_the_layering_rules() -> None:
    bad = violations(ARROWS)
    assert not bad, "imports against the layering rules:\n" + "\n".join(bad)


def test_every_package_has_a_rule() -> None:
    for package in ANY_OF_OURS:
        assert package in RULES


# -- the checks themselves can fail -----------------------------------------------------------


def _arrow(source: str, target: str, type_only: bool = False) -> Arrow:
    return Arrow(source, target, f"{source.replace('.', '/')}.py", 1, type_only)


def test_a_cycle_is_found_and_printed() -> None:
    arrows = [_arrow("petri.a", "petri.b"), _arrow("petri.b", "petri.c"), _arrow("petri.c", "petri.a"),
              _arrow("petri.c", "petri.d")]
    (comp, text), = cycles(arrows)
    assert comp == {"petri.a", "petri.b", "petri.c"}
    assert text == ("cycle: petri.a -> petri.b (petri/a.py:1), petri.b -> petri.c (petri/b.py:1), "
                    "petri.c -> petri.a (petri/c.py:1)")
    assert cycles([_arrow("petri.a", "petri.b"), _arrow("petri.b", "petri.a", type_only=True)]) == []


def test_forbidden_arrows_are_found() -> None:
    bad = [
        _arrow("petri.engine", "controller.runtime"),
        _arrow("bus.driver", "petri"),
        _arrow("sim.node", "controller.simproc"),
        _arrow("skills.base", "petri.engine"),
        _arrow("classifiers.base", "bus.codec"),
        _arrow("controller.runtime", "controller.cli.main"),
        _arrow("controller.simproc", "sim.node"),
        _arrow("experiments.report", "controller.cli.main"),
        _arrow("experiments.report", "sim.config"),
        _arrow("controller.guards", "experiments.report", type_only=True),
    ]
    assert len(violations(bad)) == len(bad)
    good = [
        _arrow("skills.base", "petri.registry"),
        _arrow("controller.cli.main", "controller.runtime"),
        _arrow("experiments.report", "controller.runtime"),
        _arrow("sim.node", "bus.driver"),
    ]
    assert violations(good) == []


@pytest.mark.parametrize(
    ("module", "code", "target"),
    [
        ("controller.x", "from .guards import GuardBank\n", "controller.guards"),
        ("controller.cli", "from .. import guards\n", "controller.guards"),
        ("controller.x", "def f():\n    import petri.engine\n", "petri.engine"),
        ("controller.x", "import importlib\nm = importlib.import_module('petri.pnml')\n", "petri.pnml"),
    ],
)
def test_the_collector_reads_each_form(module: str, code: str, target: str) -> None:
    path = ROOT / (module.replace(".", "/") + ("/__init__.py" if module == "controller.cli" else ".py"))
    collector = _Collector(module, path)
    collector.visit(ast.parse(code))
    assert [a.target for a in collector.arrows] == [target]
