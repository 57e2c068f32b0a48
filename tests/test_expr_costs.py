"""The expression language bounds its costs (issue 12, findings 9 and 10).

Statically, at validation: power towers, repetitions and concatenations that build too much,
'%' formatting of strings, too many nodes, too deep a tree, too long a text, each a located
``FILE:LINE:COL`` problem, never a RecursionError or MemoryError. At run time, a budget per
evaluation: an expression that the text cannot judge (its sizes come from tokens) and that
would build too much, or work too long, raises :class:`EvalError`, so in a real
:class:`petri.Engine` its transition does not fire and a guard fault is reported.
``cell net analyze`` checks every expression as ``cell validate`` does.
"""

from __future__ import annotations

import ast
import contextlib
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import petri
from petri import Engine, Recorder, loads_yaml
from petri.expr import MAX_NODES, MAX_RESULT, MAX_WORK, EvalContext, EvalError, ExprError, parse

ROOT = Path(__file__).resolve().parents[1]

NET = """net: costs
places:
  a: {tokens: [{n: 90000}]}
  b: {}
transitions:
  t:
    in: [a]
    out: [b]
    guard: "GUARD"
"""
GUARD_LINE, GUARD_COL = 9, 13  # where GUARD's text starts in NET (columns count from 1)


def net_file(tmp_path: Path, guard: str) -> Path:
    path = tmp_path / "net.yaml"
    path.write_text(NET.replace("GUARD", guard))
    return path


# each one exploded at run time (or in Python's parser) on the old code, and validated fine
BOMBS = [
    ("9**9**9", "power tower", 0),
    ("(9**99)**99 > 0", "power tower", 0),
    ("((((9**99)**99)**99)**99) > 0", "power tower", 3),
    ("2**100000 > 0", "exponent 100000 too large", 0),
    ("str([[0]*10000]*10000) != ''", "repetition would build", 4),
    ("len([[0]*10000]*10000) > 0", "repetition would build", 4),
    ("len('x'*60000 + 'y'*60000) > 0", "concatenation would build", 4),
    ("len('%099999999d' % 1) > 0", "'%' formatting of strings is not allowed", 4),
    ("not " * 20000 + "token.n", "characters long", 0),
    (" + ".join(["1"] * 50000) + " > 0", "characters long", 0),
    # too deep: located where the nesting passes the limit (None: somewhere in the text)
    ("not " * 150 + "token.n", "nested too deeply", None),
    ("+".join(["1"] * 1500) + " > 0", "nested too deeply", None),
    ("[" * 150 + "1" + "]" * 150 + " != []", "nested too deeply", None),
    ("(" * 250 + "1" + ")" * 250 + " > 0", "too many nested parentheses", None),
    ("[" + ",".join(["1"] * (MAX_NODES + 10)) + "] != []", f"more than {MAX_NODES:,} syntax nodes", 0),
]


@pytest.mark.parametrize(("guard", "words", "col"), BOMBS, ids=[b[1] + str(i) for i, b in enumerate(BOMBS)])
def test_costly_guards_are_located_validation_errors(tmp_path: Path, guard: str, words: str, col: int | None) -> None:
    path = net_file(tmp_path, guard)
    problems = petri.validate(path)
    assert len(problems) == 1, problems
    (p,) = problems
    assert words in p.message, p
    assert p.pos is not None and (p.pos.file, p.pos.line) == (str(path), GUARD_LINE), p
    if col is None:
        assert GUARD_COL <= p.pos.col <= GUARD_COL + len(guard), p
    else:
        assert p.pos.col == GUARD_COL + col, p
    with pytest.raises(petri.NetError):  # the engine refuses the net the same way
        Engine(petri.load(path))


def test_deep_not_chain_and_long_sum_give_expr_errors_not_recursion() -> None:
    for source in ("not " * 20000 + "x", "+".join(["1"] * 50000), "not " * 4000 + "x", "-" * 9000 + "1",
                   "+".join(["1"] * 4000), "[" * 3000 + "]" * 3000):
        with pytest.raises(ExprError):
            parse(source)


def test_the_limits_leave_ordinary_guards_alone() -> None:
    for source in ("event.force > 5 and token.try < 3", "sqrt(event.fx**2 + event.fy**2) < 2.0",
                   "(event.fx**2 + event.fy**2)**0.5 < 2.0", "[0] * 3 == [0, 0, 0]", "'ab' * 10 != ''",
                   "str(token.n) + 'x' != ''", "2 ** 64 > 0", "round(event.force, 2) >= 0"):
        parse(source)


def ctx(**token: Any) -> EvalContext:
    c = EvalContext()
    c.token = token
    c.event = {}
    return c


@pytest.mark.parametrize(
    ("source", "n", "words"),
    [
        ("str([0]*token.n) != ''", 10**6, "repetition would build"),
        ("len('ab' * token.n) > 0", 10**6, "repetition would build"),
        ("token.n ** token.n > 0", 10**6, "exponent"),
        ("(token.n ** 100) * (token.n ** 100) > 0", 2**30, "bits"),
        ("len(str([0]*token.n) + str([0]*token.n)) > 0", 30000, "concatenation would build"),
        ("round(1.5, token.n) > 0", 10**9, "ndigits"),
        # each repetition is within the result limit; together they pass the work budget
        (" + ".join(["len([0]*token.n)"] * 12) + " > 0", 90000, "run-time budget"),
    ],
)
def test_run_time_budget_raises_eval_error(source: str, n: int, words: str) -> None:
    expr = parse(source)  # the text alone cannot tell: it validates
    with pytest.raises(EvalError, match=words):
        expr(ctx(n=n))


def test_the_budget_is_per_evaluation() -> None:
    expr = parse(" + ".join(["len([0]*token.n)"] * 11) + " > 0")  # just under MAX_WORK
    for _ in range(5):  # the same compiled expression, evaluated again and again
        assert expr(ctx(n=90000)) is True
    assert 11 * 90_001 < MAX_WORK < 12 * 90_001 and MAX_RESULT >= 90_001


@pytest.mark.parametrize(
    "guard",
    [" + ".join(["len([0]*token.n)"] * 12) + " > 0",  # work budget
     "str([0]*(token.n * 100)) != ''"],  # result size
)
def test_an_exploding_guard_does_not_fire_and_is_a_fault_in_the_engine(guard: str) -> None:
    rec = Recorder()
    engine = Engine(loads_yaml(NET.replace("GUARD", guard)), observers=[rec])
    engine.run_until_idle()
    assert rec.fired == []
    assert engine.marking() == {"a": 1}
    [(kind, element, message)] = [(f.kind, f.element, f.message) for f in rec.faults]
    assert (kind, element) == ("guard", "t") and message.startswith("EvalError: ")


def test_a_binding_over_budget_is_a_binding_fault() -> None:
    text = NET.replace('    guard: "GUARD"\n', '    set: {s: "str([0]*(token.n * 100))"}\n')
    rec = Recorder()
    engine = Engine(loads_yaml(text), observers=[rec])
    engine.run_until_idle()
    assert rec.fired == [] and [f.kind for f in rec.faults] == ["binding"]


# -- cell net analyze (finding 10) -------------------------------------------------------------


def cell(*args: str) -> subprocess.CompletedProcess[str]:
    """``cell`` through its real entry point, in a process of its own."""
    return subprocess.run([sys.executable, "-m", "controller.cli.main", *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


def cell_main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``cell`` in this process (quicker; the entry point is run by :func:`cell` once)."""
    from controller.cli.main import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("guard", "words"),
    [("__import__('os')", "function '__import__' is not allowed"),
     ("token.__class__", "field '__class__' is not allowed"),
     ("9**9**9", "power tower"),
     ("token.n >", "syntax error"),
     ("undeclared(token.n)", "unknown function 'undeclared'")],
)
def test_net_analyze_checks_every_guard_like_validate(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                     guard: str, words: str) -> None:
    path = net_file(tmp_path, guard)
    code, out, err = cell_main(capsys, "net", "analyze", str(path))
    assert code == 2 and out == "", (out, err)
    assert err.startswith(f"cell: error: {path}:{GUARD_LINE}:") and words in err, err
    code, out, _err = cell_main(capsys, "validate", str(path))
    assert code == 2 and words in out


def test_net_analyze_of_an_import_guard_exits_2_through_the_entry_point(tmp_path: Path) -> None:
    path = net_file(tmp_path, "__import__('os')")
    proc = cell("net", "analyze", str(path))
    assert proc.returncode == 2 and proc.stdout == "", (proc.stdout, proc.stderr)
    assert proc.stderr.strip() == (f"cell: error: {path}:{GUARD_LINE}:{GUARD_COL}: transition 't': guard: "
                                   "function '__import__' is not allowed (starts with '_')")


def test_net_analyze_checks_bindings_and_action_parameters(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "net.yaml"
    path.write_text(
        "net: n\nuses: {actions: [go]}\nplaces:\n  a: {tokens: 1}\n  b: {action: {name: go, params: {x: '=__x'}}}\n"
        "  c: {final: done}\ntransitions:\n  t: {in: [a], out: [b], set: {y: 'open(1)'}}\n"
        "  u: {in: [b], out: [c], after: 1}\n")
    code, _out, err = cell_main(capsys, "net", "analyze", str(path))
    assert code == 2
    assert "name '__x' is not allowed" in err and "unknown function 'open'" in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith(f"{path}:")]
    assert len(lines) == 2 and all(ln.split(":")[1].isdigit() for ln in lines)


def test_net_analyze_still_analyses_nets_with_good_expressions(capsys: pytest.CaptureFixture[str]) -> None:
    code, _out, err = cell_main(capsys, "net", "analyze", str(ROOT / "cells" / "nets" / "pih_insert.yaml"), "--json")
    assert code == 0, err


# -- fuzz: nothing but petri's own error types escapes the parser ------------------------------

ALPHABET = st.sampled_from([*"abcnotkeiwr()[]{},.:+-*/%<>=!~&|^'\" 0123456789_\n\t#@\\",
                            "not ", " and ", " or ", "**", "token", "event", " if ", " else ", "lambda",
                            "__import__", "str(", "len(", "[0]*", "9**", "\x00", "é"])


def _evaluate(expr: Any) -> None:
    c = ctx(n=3, s="ab", l=[1, 2])
    c.event = {"force": 1.0, "ft": [0.0] * 6}
    with contextlib.suppress(EvalError):
        expr(c)


@pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(ALPHABET, max_size=60).map("".join))
def test_fuzz_random_text(source: str) -> None:
    try:
        expr = parse(source)
    except ExprError:
        return
    _evaluate(expr)


LEAVES = st.one_of(
    st.integers(-(2**70), 2**70).map(repr),
    st.floats(allow_nan=False).map(repr),
    st.text(max_size=5).map(repr),
    st.sampled_from(["token.n", "token.s", "token.l", "event.force", "event.ft", "True", "None", "x"]),
)


def _combine(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    binary = st.sampled_from(["+", "-", "*", "/", "//", "%", "**", "<", "==", "in", "and", "or", "is"])
    return st.one_of(
        st.tuples(children, binary, children).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        st.tuples(st.sampled_from(["not ", "-", "+", "~"]), children).map(lambda t: f"({t[0]}{t[1]})"),
        st.tuples(st.sampled_from(["str", "len", "abs", "min", "max", "round", "int", "float", "bool", "sqrt"]),
                  st.lists(children, max_size=3)).map(lambda t: f"{t[0]}({', '.join(t[1])})"),
        st.lists(children, max_size=4).map(lambda xs: f"[{', '.join(xs)}]"),
        st.tuples(children, children).map(lambda t: f"{t[0]}[{t[1]}]"),
        st.tuples(children, children, children).map(lambda t: f"({t[0]} if {t[1]} else {t[2]})"),
    )


@pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")  # the recursive strategy's repr
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.recursive(LEAVES, _combine, max_leaves=25))
def test_fuzz_random_syntax_trees(source: str) -> None:
    ast.parse(source, mode="eval")  # the strategy makes Python expressions
    try:
        expr = parse(source)
    except ExprError:
        return
    _evaluate(expr)
