"""The expression language of guards, bindings and action parameters.

A small, safe subset of Python expressions: literals, ``and``/``or``/``not``, comparisons
(chained too, and ``in``), arithmetic, ``x if c else y``, list/tuple literals, field access
(``token.try``, ``event.force``, ``wrist.force.norm``), indexing (``event.ft[2]``) and calls of
functions the host registered (``classify('dual_ft')``) or of a few built-ins (``abs``, ``min``,
``max``, ``round``, ``len``, ``int``, ``float``, ``str``, ``bool``).

Each expression is parsed once (``ast.parse(mode="eval")``), checked against a whitelist of
node types and compiled into a tree of Python closures; user text is never passed to
``eval``/``exec``/``compile``. Names resolve at run time from an :class:`EvalContext`:
``event`` (the triggering event's data), ``token`` (the merged data of the consumed tokens),
``tokens`` (data per input place), host variables and host functions.
"""

from __future__ import annotations

import ast
import io
import keyword
import math
import operator
import tokenize
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

#: names every expression may use besides host variables and functions
CONTEXT_NAMES = ("event", "token", "tokens", "now")

BUILTINS: dict[str, Callable[..., Any]] = {
    "abs": abs,
    "min": min,
    "max": max,
    "round": round,
    "len": len,
    "int": int,
    "float": float,
    "str": str,
    "bool": bool,
    "sqrt": math.sqrt,
}

#: longest string/list that ``*`` may build, and largest integer exponent of ``**``
MAX_REPEAT = 10_000
MAX_EXPONENT = 128


class ExprError(Exception):
    """A syntax error or forbidden construct, at ``line`` (1-based) and ``col`` (0-based)
    inside the expression text."""

    def __init__(self, message: str, line: int = 1, col: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.line = line
        self.col = col


class EvalError(Exception):
    """An expression failed while being evaluated (missing field, bad operand, host error)."""


@dataclass(frozen=True)
class NameUse:
    """A host name an expression uses: ``kind`` is ``"function"`` or ``"variable"``."""

    kind: str
    name: str
    line: int
    col: int


Evaluator = Callable[["EvalContext"], Any]


@dataclass
class Expr:
    """A compiled expression: call ``expr.fn(ctx)`` to evaluate it."""

    source: str
    fn: Evaluator
    #: host functions and variables it uses, with their offsets in ``source``
    uses: list[NameUse] = field(default_factory=list)
    #: True when it is a constant (its value is ``fn(None)``)
    constant: bool = False
    #: context names it reads (``event``, ``token``, ``tokens``, ``now``)
    context: frozenset[str] = frozenset()

    def __call__(self, ctx: EvalContext) -> Any:
        return self.fn(ctx)


class EvalContext:
    """What an expression sees while it is evaluated.

    The engine keeps one per run and refreshes it per firing step: ``begin_step`` forgets
    memoised calls and variable reads, so that within one step every guard sees one snapshot
    of the host's state and each function is called at most once per argument list.
    """

    __slots__ = ("_cache", "_dirty", "contextual", "event", "functions", "now", "path", "token", "tokens",
                 "transition", "variables")

    def __init__(
        self,
        functions: Mapping[str, Callable[..., Any]] | None = None,
        variables: Mapping[str, Any] | None = None,
        contextual: frozenset[str] | set[str] = frozenset(),
    ) -> None:
        self.functions: Mapping[str, Callable[..., Any]] = functions or {}
        #: functions that take this context as their first argument (they need to know which
        #: transition is asking, e.g. a classifier bound per transition)
        self.contextual: frozenset[str] = frozenset(contextual)
        #: the transition (its id) and net instance (its path) being evaluated, if any
        self.transition: str | None = None
        self.path: str | None = None
        #: a variable is a value, or a zero-argument callable read once per step
        self.variables: Mapping[str, Any] = variables or {}
        self.event: Any = None
        self.token: Any = None
        self.tokens: Any = None
        self.now: float = 0.0
        self._cache: dict[Any, Any] = {}
        self._dirty = False

    def begin_step(self) -> None:
        """Forget memoised host reads: a new firing step sees a new snapshot."""
        if self._dirty:
            self._cache.clear()
            self._dirty = False

    def var(self, name: str) -> Any:
        """The value of host variable ``name`` in this step's snapshot."""
        key = ("v", name)
        cache = self._cache
        if key in cache:
            return cache[key]
        try:
            source = self.variables[name]
        except KeyError:
            raise EvalError(f"unknown variable '{name}'") from None
        value = source() if callable(source) else source
        cache[key] = value
        self._dirty = True
        return value

    def call(self, name: str, args: tuple[Any, ...], kwargs: tuple[tuple[str, Any], ...]) -> Any:
        """Call host function ``name``, memoised per step for hashable arguments."""
        try:
            fn = self.functions[name]
        except KeyError:
            raise EvalError(f"unknown function '{name}'") from None
        contextual = name in self.contextual
        # a contextual function may answer differently per transition: memoise per transition
        key = ("f", name, args, kwargs, self.path, self.transition) if contextual else ("f", name, args, kwargs)
        try:
            if key in self._cache:
                return self._cache[key]
            hashable = True
        except TypeError:  # unhashable arguments: call without memo
            hashable = False
        value = fn(self, *args, **dict(kwargs)) if contextual else fn(*args, **dict(kwargs))
        if hashable:
            self._cache[key] = value
            self._dirty = True
        return value


def get_field(obj: Any, name: str) -> Any:
    """``obj.name`` in expressions: a key of a mapping, else a public attribute."""
    if type(obj) is dict:  # token and event data: the common case, checked first
        try:
            return obj[name]
        except KeyError:
            raise EvalError(f"no field '{name}'") from None
    if isinstance(obj, Mapping):
        try:
            return obj[name]
        except KeyError:
            raise EvalError(f"no field '{name}'") from None
    if obj is None:
        raise EvalError(f"no field '{name}' (value is None)")
    try:
        return getattr(obj, name)
    except AttributeError:
        raise EvalError(f"no field '{name}'") from None


def _index(obj: Any, key: Any) -> Any:
    try:
        return obj[key]
    except (KeyError, IndexError, TypeError) as exc:
        raise EvalError(f"bad index {key!r}: {exc}") from None


def _mul(a: Any, b: Any) -> Any:
    for seq, n in ((a, b), (b, a)):
        if isinstance(seq, str | list | tuple) and isinstance(n, int) and n * len(seq) > MAX_REPEAT:
            raise EvalError("repetition too long")
    return a * b


def _pow(a: Any, b: Any) -> Any:
    if isinstance(b, int) and isinstance(a, int) and abs(b) > MAX_EXPONENT:
        raise EvalError("exponent too large")
    return a**b


_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: _mul,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
    ast.Mod: operator.mod,
    ast.Pow: _pow,
}
_CMPOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
    ast.Is: operator.is_,
    ast.IsNot: operator.is_not,
}


def parse(source: str) -> Expr:
    """Parse and compile ``source``; raises :class:`ExprError` with its offset."""
    if not isinstance(source, str):
        raise ExprError(f"an expression must be a string, not {type(source).__name__}")
    if not source.strip():
        raise ExprError("empty expression")
    stripped = source.strip()
    lead = len(source) - len(source.lstrip())
    # an expression over several lines (a YAML block scalar) is parsed as if parenthesised,
    # so that its line breaks are free; positions are mapped back below
    wrap = "\n" in stripped
    text, renamed = _free_keyword_fields(f"({stripped}\n)" if wrap else stripped)
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        line, col = exc.lineno or 1, max((exc.offset or 1) - 1, 0)
        if wrap and line > stripped.count("\n") + 1:  # at the added ')': the end of the text
            line, col = stripped.count("\n") + 1, len(stripped.rsplit("\n", 1)[-1])
        elif wrap and line == 1:
            col = max(col - 1, 0)
        raise ExprError(f"syntax error in expression: {exc.msg}", line, col + (lead if line == 1 else 0)) from None
    compiler = _Compiler(lead, renamed, shift=1 if wrap else 0)
    fn = compiler.compile(tree.body)
    return Expr(
        source,
        fn,
        compiler.uses,
        constant=isinstance(tree.body, ast.Constant),
        context=frozenset(compiler.context),
    )


def syntax_tree(source: str) -> ast.Expression:
    """The Python syntax tree of an expression, for hosts that inspect expressions (e.g. to
    find which classifiers a guard calls). Fields named like keywords (``token.try``) appear
    under a placeholder name; offsets are those of ``source``. Raises ``SyntaxError``."""
    text, _renamed = _free_keyword_fields(source)
    return ast.parse(text, mode="eval")


def _free_keyword_fields(text: str) -> tuple[str, dict[tuple[int, int], str]]:
    """Let fields be named like Python keywords (``token.try``, as seed 002's retry counter
    is): after a ``.``, a keyword is replaced by a same-length placeholder, whose position
    the compiler maps back to the real name. Offsets stay exact."""
    renamed: dict[tuple[int, int], str] = {}
    try:
        toks = list(tokenize.generate_tokens(io.StringIO(text).readline))
    except (tokenize.TokenError, SyntaxError):
        return text, renamed
    lines = text.split("\n")
    prev = None
    for tok in toks:
        if (
            tok.type == tokenize.NAME
            and keyword.iskeyword(tok.string)
            and prev is not None
            and prev.type == tokenize.OP
            and prev.string == "."
        ):
            (line, col) = tok.start
            row = lines[line - 1]
            lines[line - 1] = row[:col] + "Z" * len(tok.string) + row[col + len(tok.string) :]
            renamed[(line, col)] = tok.string
        if tok.type not in (tokenize.NL, tokenize.COMMENT):
            prev = tok
    return "\n".join(lines), renamed


def constant(value: Any) -> Expr:
    """An expression that always yields ``value``."""
    return Expr(repr(value), lambda _ctx: value, constant=True)


class _Compiler:
    def __init__(
        self, lead: int, renamed: dict[tuple[int, int], str] | None = None, shift: int = 0
    ) -> None:
        self.renamed = renamed or {}
        self.shift = shift  # columns added before the text on line 1 (the wrapping '(')
        self.uses: list[NameUse] = []
        self.context: set[str] = set()
        self.lead = lead  # leading blanks stripped before parsing

    def _pos(self, node: ast.AST) -> tuple[int, int]:
        line = getattr(node, "lineno", 1)
        col = getattr(node, "col_offset", 0)
        return line, col + (self.lead - self.shift if line == 1 else 0)

    def fail(self, node: ast.AST, message: str) -> ExprError:
        return ExprError(message, *self._pos(node))

    def compile(self, node: ast.AST) -> Evaluator:
        c = self.compile
        if isinstance(node, ast.Constant):
            value = node.value
            if not isinstance(value, int | float | str | bool | type(None)):
                raise self.fail(node, f"constant {value!r} is not allowed")
            return lambda _ctx: value
        if isinstance(node, ast.Name):
            return self._name(node)
        if isinstance(node, ast.Attribute):
            if self.renamed and node.end_lineno is not None and node.end_col_offset is not None:
                key = (node.end_lineno, node.end_col_offset - len(node.attr))
                node.attr = self.renamed.get(key, node.attr)
            if node.attr.startswith("_"):
                raise self.fail(node, f"field '{node.attr}' is not allowed (starts with '_')")
            obj, attr = c(node.value), node.attr
            return lambda ctx: get_field(obj(ctx), attr)
        if isinstance(node, ast.Subscript):
            if isinstance(node.slice, ast.Slice):
                raise self.fail(node, "slices are not allowed")
            obj, key = c(node.value), c(node.slice)
            return lambda ctx: _index(obj(ctx), key(ctx))
        if isinstance(node, ast.BoolOp):
            parts = [c(v) for v in node.values]
            if isinstance(node.op, ast.And):

                def and_(ctx: EvalContext) -> Any:
                    value = True
                    for part in parts:
                        value = part(ctx)
                        if not value:
                            return value
                    return value

                return and_

            def or_(ctx: EvalContext) -> Any:
                value = False
                for part in parts:
                    value = part(ctx)
                    if value:
                        return value
                return value

            return or_
        if isinstance(node, ast.UnaryOp):
            operand = c(node.operand)
            if isinstance(node.op, ast.Not):
                return lambda ctx: not operand(ctx)
            if isinstance(node.op, ast.USub):
                return lambda ctx: -operand(ctx)
            if isinstance(node.op, ast.UAdd):
                return lambda ctx: +operand(ctx)
            raise self.fail(node, f"operator {type(node.op).__name__} is not allowed")
        if isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            if op is None:
                raise self.fail(node, f"operator {type(node.op).__name__} is not allowed")
            left, right = c(node.left), c(node.right)
            return lambda ctx: op(left(ctx), right(ctx))
        if isinstance(node, ast.Compare):
            return self._compare(node)
        if isinstance(node, ast.IfExp):
            test, body, orelse = c(node.test), c(node.body), c(node.orelse)
            return lambda ctx: body(ctx) if test(ctx) else orelse(ctx)
        if isinstance(node, ast.List | ast.Tuple):
            items = [c(e) for e in node.elts]
            if isinstance(node, ast.List):
                return lambda ctx: [i(ctx) for i in items]
            return lambda ctx: tuple(i(ctx) for i in items)
        if isinstance(node, ast.Call):
            return self._call(node)
        raise self.fail(node, f"{type(node).__name__} is not allowed in expressions")

    def _name(self, node: ast.Name) -> Evaluator:
        name = node.id
        if name in CONTEXT_NAMES:
            self.context.add(name)
        if name == "event":
            return lambda ctx: ctx.event
        if name == "token":
            return lambda ctx: ctx.token
        if name == "tokens":
            return lambda ctx: ctx.tokens
        if name == "now":
            return lambda ctx: ctx.now
        if name.startswith("_"):
            raise self.fail(node, f"name '{name}' is not allowed (starts with '_')")
        if name in BUILTINS:
            raise self.fail(node, f"'{name}' is a function; call it")
        self.uses.append(NameUse("variable", name, *self._pos(node)))
        return lambda ctx: ctx.var(name)

    def _compare(self, node: ast.Compare) -> Evaluator:
        first = self.compile(node.left)
        rest = []
        for op, comp in zip(node.ops, node.comparators, strict=True):
            fn = _CMPOPS.get(type(op))
            if fn is None:
                raise self.fail(node, f"comparison {type(op).__name__} is not allowed")
            rest.append((fn, self.compile(comp)))
        if len(rest) == 1:
            ((fn, right),) = rest
            return lambda ctx: fn(first(ctx), right(ctx))

        def chain(ctx: EvalContext) -> bool:
            left = first(ctx)
            for fn, comp in rest:
                right = comp(ctx)
                if not fn(left, right):
                    return False
                left = right
            return True

        return chain

    def _call(self, node: ast.Call) -> Evaluator:
        if not isinstance(node.func, ast.Name):
            raise self.fail(node, "only named functions can be called (no methods)")
        name = node.func.id
        if name.startswith("_"):
            raise self.fail(node, f"function '{name}' is not allowed (starts with '_')")
        for kw in node.keywords:
            if kw.arg is None:
                raise self.fail(node, "'**' arguments are not allowed")
        if any(isinstance(a, ast.Starred) for a in node.args):
            raise self.fail(node, "'*' arguments are not allowed")
        args = [self.compile(a) for a in node.args]
        kwargs = [(str(kw.arg), self.compile(kw.value)) for kw in node.keywords]
        builtin = BUILTINS.get(name)
        if builtin is not None:

            def call_builtin(ctx: EvalContext) -> Any:
                try:
                    return builtin(*[a(ctx) for a in args], **{k: v(ctx) for k, v in kwargs})
                except (TypeError, ValueError) as exc:
                    raise EvalError(f"{name}(): {exc}") from None

            return call_builtin
        self.uses.append(NameUse("function", name, *self._pos(node)))

        def call_host(ctx: EvalContext) -> Any:
            return ctx.call(
                name, tuple(a(ctx) for a in args), tuple((k, v(ctx)) for k, v in kwargs)
            )

        return call_host
