"""The test suite stands alone: no test reads outside the repository.

A fresh ``git clone`` has nothing beside it, so a test that reads a directory beside the clone
(as the MCC conformance tests once read CI's shared conformance set) fails at collection on
every machine but CI's. Two checks over
every file under ``tests/``:

- text: no reference to a ``shared`` directory beside or above the clone;
- code: path arithmetic from ``__file__`` (``Path(__file__).parents[k]``, ``.parent``,
  ``/ ".."``, ``os.path.dirname``) never climbs above the repository root, followed through
  module-level names such as ``ROOT`` and through names bound inside functions.

Data a test needs goes into ``tests/data/`` (see ``tests/data/mcc/README.md``).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TESTS = ROOT / "tests"

# Spelled in pieces so that this file does not match its own patterns.
_NAME = "shared"
TEXT_PATTERNS = (re.compile(r"\.\./" + _NAME + r"\b"), re.compile("/" + _NAME + "/"))


def _text_problems(rel: str, text: str) -> list[str]:
    out = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for pattern in TEXT_PATTERNS:
            if pattern.search(line):
                out.append(f"{rel}:{lineno}: refers to a directory outside the repository: {line.strip()}")
    return out


class _Climb(ast.NodeVisitor):
    """Follows path values derived from ``__file__`` and reports any that leave the repository.

    A value's *depth* is how many path components it lies below the repository root (the
    test file itself counts its own name); below zero is outside the clone.
    """

    def __init__(self, rel: str) -> None:
        self.rel = rel
        self.file_depth = len(Path(rel).parts)
        self.names: dict[str, int] = {}
        self.problems: list[str] = []

    def depth(self, node: ast.expr) -> int | None:
        """Depth of a path expression, or None when it is not one we follow."""
        if isinstance(node, ast.Name):
            if node.id == "__file__":
                return self.file_depth
            return self.names.get(node.id)
        if isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            if name in ("Path", "PurePath") and len(node.args) == 1:
                return self.depth(node.args[0])
            if isinstance(func, ast.Attribute) and name in ("resolve", "absolute"):
                return self.depth(func.value)
            if name in ("dirname",) and len(node.args) == 1:  # os.path.dirname
                inner = self.depth(node.args[0])
                return None if inner is None else inner - 1
            if name in ("abspath", "realpath", "normpath") and len(node.args) == 1:
                return self.depth(node.args[0])
            if name == "join" and node.args:  # os.path.join(base, "..", "x")
                base = self.depth(node.args[0])
                return None if base is None else self._add_parts(base, node.args[1:])
            if isinstance(func, ast.Attribute) and name == "joinpath":
                base = self.depth(func.value)
                return None if base is None else self._add_parts(base, node.args)
            return None
        if isinstance(node, ast.Attribute) and node.attr == "parent":
            inner = self.depth(node.value)
            return None if inner is None else inner - 1
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Attribute) and node.value.attr == "parents":
            inner = self.depth(node.value.value)
            index = node.slice
            if inner is not None and isinstance(index, ast.Constant) and isinstance(index.value, int):
                return inner - 1 - index.value
            return None
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            base = self.depth(node.left)
            return None if base is None else self._add_parts(base, [node.right])
        return None

    def _add_parts(self, base: int, parts: list[ast.expr]) -> int | None:
        depth = base
        for part in parts:
            if not (isinstance(part, ast.Constant) and isinstance(part.value, str)):
                return depth  # a computed name: one more level down, at least not upward
            if part.value.startswith("/"):
                return None  # an absolute path: the text check covers the ones that matter
            for piece in Path(part.value).parts:
                depth += -1 if piece == ".." else 0 if piece == "." else 1
                if depth < 0:
                    return depth
        return depth

    def check(self, node: ast.expr) -> int | None:
        d = self.depth(node)
        if d is not None and d < 0:
            self.problems.append(
                f"{self.rel}:{node.lineno}: path climbs {-d} level(s) above the repository root: "
                f"{ast.unparse(node)}"
            )
        return d

    def generic_visit(self, node: ast.AST) -> None:
        if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
            d = self.check(node.value)
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                if isinstance(target, ast.Name):
                    if d is None:
                        self.names.pop(target.id, None)
                    else:
                        self.names[target.id] = d
            self.visit(node.value)
            return
        if isinstance(node, ast.expr):
            self.check(node)
        super().generic_visit(node)


def _code_problems(rel: str, text: str) -> list[str]:
    climb = _Climb(rel)
    climb.visit(ast.parse(text, filename=rel))
    return list(dict.fromkeys(climb.problems))


def _files() -> list[Path]:
    return sorted(p for p in TESTS.rglob("*") if p.is_file() and "__pycache__" not in p.parts)


def test_no_test_reads_outside_the_repository() -> None:
    problems: list[str] = []
    scanned = 0
    for path in _files():
        rel = path.relative_to(ROOT).as_posix()
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue  # binary data (gzip, npz, png): no paths in it
        scanned += 1
        problems += _text_problems(rel, text)
        if path.suffix == ".py":
            problems += _code_problems(rel, text)
    assert scanned > 40  # the scan did see the suite (and this file)
    assert not problems, "\n".join(problems)


# -- the checks themselves can fail --------------------------------------------------------

UP = ".."
BAD_CODE = [
    "from pathlib import Path\nX = Path(__file__).resolve().parents[1].parent / 'data'\n",
    "from pathlib import Path\nROOT = Path(__file__).resolve().parent.parent\nX = ROOT.parent / 'data'\n",
    "from pathlib import Path\nROOT = Path(__file__).parents[1]\ndef f():\n    return ROOT / '" + UP + "' / 'x'\n",
    "import os\nX = os.path.join(os.path.dirname(os.path.dirname(__file__)), '" + UP + "', 'x')\n",
    "from pathlib import Path\ndef f():\n    here = Path(__file__).parent\n    return here.parents[1]\n",
]
GOOD_CODE = [
    "from pathlib import Path\nROOT = Path(__file__).resolve().parent.parent\nX = ROOT / 'cells' / '" + UP + "' / 'docs'\n",
    "from pathlib import Path\nX = Path(__file__).resolve().parent / 'data' / 'mcc'\n",
    "from pathlib import Path\ndef f(tmp_path: Path):\n    return tmp_path.parent / 'x'\n",  # not from __file__
]


@pytest.mark.parametrize("code", BAD_CODE)
def test_the_code_check_catches_climbing_paths(code: str) -> None:
    assert _code_problems("tests/test_x.py", code), code


@pytest.mark.parametrize("code", GOOD_CODE)
def test_the_code_check_accepts_paths_inside(code: str) -> None:
    assert _code_problems("tests/test_x.py", code) == []


def test_the_text_check_catches_shared_paths() -> None:
    assert _text_problems("x", "MCC = '" + UP + "/" + _NAME + "/conformance'")
    assert _text_problems("x", "open('/data/" + _NAME + "/x.tsv')")
    assert _text_problems("x", "a shared machine, sharedmem") == []
