"""The expression language: what it computes, what it refuses, where errors are."""

from __future__ import annotations

from typing import Any

import pytest

from petri.expr import EvalContext, EvalError, ExprError, parse


def ev(source: str, **names: Any) -> Any:
    ctx = EvalContext(functions=names.pop("functions", {}), variables=names.pop("variables", {}))
    ctx.event = names.get("event")
    ctx.token = names.get("token")
    ctx.tokens = names.get("tokens")
    return parse(source)(ctx)


@pytest.mark.parametrize(
    ("source", "value"),
    [
        ("1 + 2 * 3", 7),
        ("7 // 2 + 7 % 2 - 2 ** 3", -4),
        ("10 / 4", 2.5),
        ("-3 < -2 < -1", True),
        ("1 < 3 < 2", False),
        ("not (1 == 1) or 2 >= 2", True),
        ("0 and 1/0", 0),  # short-circuit: the division never runs
        ("'x+' in ['x+', 'x-']", True),
        ("3 not in (1, 2)", True),
        ("'a' if 2 > 1 else 'b'", "a"),
        ("None is None", True),
        ("abs(-2) + max(1, 5) + min([4, 3]) + round(2.6) + len('ab')", 15),
        ("sqrt(16.0)", 4.0),
    ],
)
def test_evaluates(source: str, value: Any) -> None:
    assert ev(source) == value


def test_fields_of_tokens_events_and_host_objects() -> None:
    class Wrench:
        norm = 12.5

    class Reading:
        force = Wrench()

    assert ev("event.force > 10 and token.try < 2", event={"force": 11}, token={"try": 1})
    assert ev("wrist.force.norm", variables={"wrist": Reading()}) == 12.5
    assert ev("event.ft[2] + tokens.a['n']", event={"ft": [0, 1, 5]}, tokens={"a": {"n": 1}}) == 6


def test_python_keywords_can_be_field_names() -> None:
    assert ev("token.try + 1", token={"try": 1}) == 2
    assert ev("token.from == token.if", token={"from": 1, "if": 1})


def test_host_functions_with_keyword_arguments() -> None:
    assert ev("classify('dual_ft', top=2)", functions={"classify": lambda m, top: f"{m}:{top}"}) == "dual_ft:2"


def test_function_calls_are_memoised_per_step() -> None:
    calls: list[Any] = []
    ctx = EvalContext(functions={"f": lambda x: calls.append(x) or x})
    expr = parse("f(1) + f(1) + f(2)")
    assert expr(ctx) == 4 and calls == [1, 2]
    ctx.begin_step()
    expr(ctx)
    assert calls == [1, 2, 1, 2]


def test_variables_are_read_once_per_step() -> None:
    reads = iter(range(10))
    ctx = EvalContext(variables={"v": lambda: next(reads)})
    expr = parse("v + v")
    assert expr(ctx) == 0
    ctx.begin_step()
    assert expr(ctx) == 2


def test_records_host_names_with_offsets() -> None:
    expr = parse("classify('x') == 'a' and  wrist.force > limit")
    assert [(u.kind, u.name, u.col) for u in expr.uses] == [
        ("function", "classify", 0),
        ("variable", "wrist", 26),
        ("variable", "limit", 40),
    ]
    assert parse("event.x and token.y").context == {"event", "token"}


@pytest.mark.parametrize(
    ("source", "message", "col"),
    [
        ("__import__('os')", "not allowed", 0),
        ("token.__class__", "field '__class__' is not allowed", 0),
        ("(lambda: 1)()", "only named functions can be called", 0),
        ("token.get('x')", "only named functions can be called", 0),
        ("[x for x in token]", "ListComp is not allowed", 0),
        ("{'a': 1}", "Dict is not allowed", 0),
        ("x := 1", "syntax error", 2),
        ("1 +", "syntax error", 0),
        ("a[1:2]", "slices are not allowed", 0),
        ("1 << 2", "operator LShift is not allowed", 0),
        ("  token.y ==", "syntax error", 2),  # Python points at the start of the incomplete expression
        ("abs", "'abs' is a function; call it", 0),
        ("f(*args)", "'*' arguments are not allowed", 0),
        ("", "empty expression", 0),
    ],
)
def test_refuses_with_offset(source: str, message: str, col: int) -> None:
    with pytest.raises(ExprError) as err:
        parse(source)
    assert message in err.value.message
    assert err.value.col == col


@pytest.mark.parametrize(
    ("source", "names"),
    [
        ("token.missing", {"token": {}}),
        ("event.force", {"event": None}),
        ("nope()", {}),
        ("unknown_var", {}),
        ("'a' * token.n", {"token": {"n": 1_000_000}}),  # the text alone cannot say (static check)
        ("2 ** token.n", {"token": {"n": 100_000}}),
        ("event.ft[9]", {"event": {"ft": [1]}}),
    ],
)
def test_runtime_failures_raise(source: str, names: dict[str, Any]) -> None:
    with pytest.raises((EvalError, ZeroDivisionError, TypeError)):
        ev(source, **names)


def test_never_uses_eval() -> None:
    from pathlib import Path

    import petri.expr as module

    text = Path(module.__file__).read_text(encoding="utf-8")
    # the names are built so that this test itself is not a hit for source scans
    builtin_eval, builtin_exec = "ev" + "al(", "ex" + "ec("
    assert builtin_eval not in text.replace('mode="eval"', "").replace("def _eval(", "")
    assert builtin_exec not in text


def test_expressions_may_span_lines() -> None:
    assert ev("token.x > 1\n  and token.try < 2\n", token={"x": 2, "try": 1})
    with pytest.raises(ExprError) as err:
        parse("token.x > 1\nand")
    assert (err.value.line, err.value.col) == (2, 3)
    assert parse("1 +\n  nope()").uses[0].line == 2
