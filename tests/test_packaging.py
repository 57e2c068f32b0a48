"""Packaging: every third-party import is declared in pyproject.toml, so ``pip install .``
brings what the code needs (the Makefile's ``--no-deps`` install from requirements.txt would
hide a missing one); and the pins cover every declaration."""

from __future__ import annotations

import ast
import importlib.metadata
import re
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))


def _norm(name: str) -> str:
    """A distribution name as PEP 503 compares them."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _names(requirements: list[str]) -> set[str]:
    """The distribution names of PEP 508 requirement strings."""
    out = set()
    for req in requirements:
        m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req)
        assert m, f"pyproject.toml: cannot read the requirement {req!r}"
        out.add(_norm(m.group(1)))
    return out


def _our_packages() -> list[str]:
    """The top-level packages pyproject ships (``tool.setuptools.packages.find.include``)."""
    include = PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"]
    return sorted({pattern.rstrip("*").rstrip(".") for pattern in include})


def _imports(paths: list[Path]) -> Iterator[tuple[str, Path, int]]:
    """(top-level module, file, line) of every absolute import in ``paths``' .py files."""
    for base in paths:
        for f in sorted(base.rglob("*.py")):
            if ".venv" in f.parts:
                continue
            tree = ast.parse(f.read_text(encoding="utf-8"), filename=str(f))
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    for alias in node.names:
                        yield alias.name.split(".")[0], f, node.lineno
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    yield node.module.split(".")[0], f, node.lineno


def _undeclared(paths: list[Path], declared: set[str], local: set[str], root: Path = ROOT) -> list[str]:
    """One line per import of ``paths`` that no declared distribution provides."""
    ours = set(_our_packages()) | local
    dists = importlib.metadata.packages_distributions()
    problems = []
    for top, f, line in _imports(paths):
        if top in ours or top in sys.stdlib_module_names or top == "__future__":
            continue
        where = f"{f.relative_to(root)}:{line}"
        provided = {_norm(d) for d in dists.get(top, [])}
        if not provided and _norm(top) in declared:
            continue  # an optional peer not installed here (bench/'s), declared under its name
        if not provided:
            problems.append(f"{where}: imports {top!r}, which no installed distribution provides")
        elif not provided & declared:
            problems.append(f"{where}: imports {top!r} from {sorted(provided)}, not declared in pyproject.toml")
    return sorted(set(problems))


def test_every_import_of_our_packages_is_a_declared_dependency() -> None:
    packages = _our_packages()
    assert {"petri", "bus", "controller", "skills", "classifiers", "sim"} <= set(packages)
    # a runtime extra's package may be imported where the feature lives (its users are told
    # which extra to install when it is missing): `distributed` by experiments/cluster.py
    extras = PYPROJECT["project"]["optional-dependencies"]
    runtime_extras = set().union(*(_names(v) for k, v in extras.items() if k not in ("dev", "bench")))
    declared = _names(PYPROJECT["project"]["dependencies"]) | runtime_extras
    assert _undeclared([ROOT / p for p in packages], declared, set()) == []


def test_tests_and_benchmarks_import_only_dependencies_and_their_extras() -> None:
    extras = PYPROJECT["project"]["optional-dependencies"]
    declared = set().union(_names(PYPROJECT["project"]["dependencies"]), *(_names(v) for v in extras.values()))
    # their own helper modules (tests/waiting.py, conftest, a benchmark's sibling module)
    local = {"tests", "bench"} | {f.stem for d in ("tests", "bench") for f in (ROOT / d).rglob("*.py")}
    assert _undeclared([ROOT / "tests", ROOT / "bench"], declared, local) == []


def test_requirements_pin_every_declared_dependency() -> None:
    # `make setup` installs requirements.txt and then the project with --no-deps: a dependency
    # declared but not pinned would be missing from the venv it builds
    pinned = {_norm(line.split("==")[0]) for line in (ROOT / "requirements.txt").read_text().splitlines()
              if line.strip() and not line.startswith("#")}
    extras = PYPROJECT["project"]["optional-dependencies"]
    wanted = _names(PYPROJECT["project"]["dependencies"]) | _names(extras["dev"])
    assert sorted(wanted - pinned) == []


def test_the_check_finds_an_undeclared_import(tmp_path: Path) -> None:
    (tmp_path / "mod.py").write_text("import yaml\nfrom numpy import array\nimport os\n")
    problems = _undeclared([tmp_path], {"numpy"}, set(), root=tmp_path)
    assert problems == ["mod.py:1: imports 'yaml' from ['pyyaml'], not declared in pyproject.toml"]
