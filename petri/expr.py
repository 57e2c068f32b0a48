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

Costs are bounded twice (docs/petri.md "Costs and limits"): :func:`parse` refuses, with the
offset, a text too long, a tree too deep or too big, power towers, and repetitions or
concatenations whose sizes the text fixes and which build too much; at run time the operators
whose work grows with their operands charge a :class:`Budget` per evaluation, and passing it
(or building a value too big) is an :class:`EvalError`, like any other failed evaluation.
"""

from __future__ import annotations

import ast
import io
import keyword
import math
import operator
import tokenize
import warnings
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

# -- cost limits (docs/petri.md "Costs and limits", docs/security.md section 2) ---------------
#: characters of one expression's text (checked before Python's parser sees it, which recurses)
MAX_SOURCE = 10_000
#: nodes of one expression's syntax tree, and its nesting depth
MAX_NODES = 2_000
MAX_DEPTH = 100
#: largest integer exponent of ``**``, and largest integer (in bits) ``**`` and ``*`` may build
MAX_EXPONENT = 128
MAX_INT_BITS = 4_096
#: largest value (elements and characters, nested ones counted) an operator may build
MAX_RESULT = 100_000
#: former name of :data:`MAX_RESULT`
MAX_REPEAT = MAX_RESULT
#: work units (elements copied, characters built, 64-bit digits of integers) per evaluation
MAX_WORK = 1_000_000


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


class Budget:
    """The run-time budget of one evaluation: every operator whose work grows with its
    operands (repetition, concatenation, powers, ``str()``) charges it, and a charge past
    :data:`MAX_WORK` raises :class:`EvalError` (so a guard is false, with a fault).

    An evaluation visits each node of its tree at most once (the language has no loops), so
    :data:`MAX_NODES` already bounds the steps; what a budget bounds is the size of the
    values those steps build. One budget per compiled expression, reset when an evaluation
    starts: the engine evaluates from one thread.
    """

    __slots__ = ("spent",)

    def __init__(self) -> None:
        self.spent = 0

    def charge(self, units: int) -> None:
        """Spend ``units``; :class:`EvalError` past :data:`MAX_WORK`."""
        self.spent += units
        if self.spent > MAX_WORK:
            raise EvalError(f"expression exceeds its run-time budget ({MAX_WORK:,} work units per evaluation)")


_SEQ = (str, list, tuple)


def value_size(value: Any, limit: int = MAX_RESULT) -> int:
    """Elements and characters of ``value``, nested ones counted (an integer counts one per 64
    bits); counting stops once past ``limit``, so it costs at most about ``limit`` steps."""
    total = 0
    stack = [value]
    while stack:
        v = stack.pop()
        t = type(v)
        total += 1
        if t is str:
            total += len(v)
        elif t is list or t is tuple:
            stack.extend(v)
        elif t is dict:
            total += len(v)
            stack.extend(v.values())
        elif t is int:
            total += v.bit_length() // 64
        if total > limit:
            return total
    return total


def _repeat(budget: Budget, seq: Any, n: int) -> Any:
    size = (value_size(seq, MAX_RESULT) - 1) * max(n, 0) + 1  # the container itself once
    if size > MAX_RESULT:
        raise EvalError(f"repetition would build {size:,} elements (limit {MAX_RESULT:,})")
    budget.charge(size)
    return seq * n


def _mul(budget: Budget, a: Any, b: Any) -> Any:
    ta, tb = type(a), type(b)
    if ta is float or tb is float:  # the common case first
        return a * b
    if isinstance(a, _SEQ) and isinstance(b, int):
        return _repeat(budget, a, b)
    if isinstance(b, _SEQ) and isinstance(a, int):
        return _repeat(budget, b, a)
    if ta is int and tb is int:
        bits = a.bit_length() + b.bit_length()
        if bits > MAX_INT_BITS:
            raise EvalError(f"product of {bits} bits is too large (limit {MAX_INT_BITS} bits)")
        budget.charge(bits // 64)
    return a * b


def _pow(budget: Budget, a: Any, b: Any) -> Any:
    if isinstance(b, int) and isinstance(a, int):
        if abs(b) > MAX_EXPONENT:
            raise EvalError(f"exponent {b} too large (limit {MAX_EXPONENT})")
        bits = a.bit_length() * abs(b)
        if bits > MAX_INT_BITS:
            raise EvalError(f"power of about {bits} bits is too large (limit {MAX_INT_BITS} bits)")
        budget.charge(bits // 64)
    return a**b


def _add(budget: Budget, a: Any, b: Any) -> Any:
    value = a + b
    t = type(value)
    if t is str or t is list or t is tuple:
        n = len(value)
        if n > MAX_RESULT:
            raise EvalError(f"concatenation would build {n:,} elements (limit {MAX_RESULT:,})")
        budget.charge(n)
    return value


def _mod(budget: Budget, a: Any, b: Any) -> Any:
    if isinstance(a, str):  # printf formatting: '%99999999d' builds any size
        raise EvalError("'%' formatting of strings is not allowed")
    return a % b


def _sized_builtin(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """A built-in whose work grows with its arguments' size, charging the budget first."""

    def call(budget: Budget, *args: Any, **kwargs: Any) -> Any:
        size = sum(value_size(a, MAX_RESULT + 1) for a in args)
        if name == "str" and size > MAX_RESULT:
            raise EvalError(f"str() of a value of {size:,} elements (limit {MAX_RESULT:,})")
        if name == "round" and len(args) > 1 and isinstance(args[1], int) and abs(args[1]) > 400:
            raise EvalError("round(): ndigits out of range (limit 400)")
        budget.charge(size)
        return fn(*args, **kwargs)

    return call


#: operators that take the evaluation's budget as their first argument
_CHARGED_BINOPS: dict[type, Callable[[Budget, Any, Any], Any]] = {
    ast.Add: _add,
    ast.Mult: _mul,
    ast.Pow: _pow,
    ast.Mod: _mod,
}
#: built-ins whose work grows with their arguments (``len``, ``abs``, ... do not)
_CHARGED_BUILTINS = ("str", "min", "max", "round", "int", "float")


_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Sub: operator.sub,
    ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv,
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
    if len(stripped) > MAX_SOURCE:
        raise ExprError(f"expression is {len(stripped):,} characters long (limit {MAX_SOURCE:,})", 1, lead)
    text, renamed = _free_keyword_fields(f"({stripped}\n)" if wrap else stripped)
    try:
        with warnings.catch_warnings():  # '1and x': Python's SyntaxWarning is not the user's output
            warnings.simplefilter("ignore", SyntaxWarning)
            tree = ast.parse(text, mode="eval")
    except (RecursionError, MemoryError):  # Python's parser recurses per nesting level
        raise ExprError(f"expression nested too deeply (limit {MAX_DEPTH} levels)", 1, lead) from None
    except SyntaxError as exc:
        line, col = exc.lineno or 1, max((exc.offset or 1) - 1, 0)
        if wrap and line > stripped.count("\n") + 1:  # at the added ')': the end of the text
            line, col = stripped.count("\n") + 1, len(stripped.rsplit("\n", 1)[-1])
        elif wrap and line == 1:
            col = max(col - 1, 0)
        raise ExprError(f"syntax error in expression: {exc.msg}", line, col + (lead if line == 1 else 0)) from None
    compiler = _Compiler(lead, renamed, shift=1 if wrap else 0)
    compiler.check_costs(tree.body)
    body = compiler.compile(tree.body)
    fn = body
    if compiler.charged:  # else nothing can grow: no budget to keep
        budget = compiler.budget

        def budgeted(ctx: EvalContext) -> Any:
            budget.spent = 0
            return body(ctx)

        fn = budgeted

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
    if len(source) > MAX_SOURCE:
        raise SyntaxError(f"expression is {len(source):,} characters long (limit {MAX_SOURCE:,})")
    text, _renamed = _free_keyword_fields(source)
    try:
        return ast.parse(text, mode="eval")
    except (RecursionError, MemoryError):
        raise SyntaxError(f"expression nested too deeply (limit {MAX_DEPTH} levels)") from None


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
        self.budget = Budget()
        #: whether an operator charging :attr:`budget` was compiled (else no budget is kept)
        self.charged = False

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
            if isinstance(node.op, ast.USub | ast.UAdd):
                sign = operator.neg if isinstance(node.op, ast.USub) else operator.pos

                def unary(ctx: EvalContext) -> Any:
                    try:
                        return sign(operand(ctx))
                    except TypeError as exc:
                        raise EvalError(str(exc)) from None

                return unary
            raise self.fail(node, f"operator {type(node.op).__name__} is not allowed")
        if isinstance(node, ast.BinOp):
            return self._binop(node)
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

    def check_costs(self, root: ast.AST) -> None:
        """The static cost check: size and depth of the tree, then what it would build."""
        nodes = 0
        stack: list[tuple[ast.AST, int]] = [(root, 1)]
        while stack:  # not recursive: this is what makes deep trees safe to compile
            node, depth = stack.pop()
            nodes += 1
            if nodes > MAX_NODES:
                raise self.fail(root, f"expression has more than {MAX_NODES:,} syntax nodes")
            if depth > MAX_DEPTH:
                raise self.fail(node, f"expression nested too deeply (limit {MAX_DEPTH} levels)")
            stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))
        self._static_size(root)

    def _static_size(self, node: ast.AST) -> int | None:
        """An estimate of the size (:func:`value_size`) of the value ``node`` builds, when the
        text fixes it (``None``: known only at run time); refuses what is too big already."""
        size = self._static_size
        if isinstance(node, ast.Constant):
            v = node.value
            return 1 + (len(v) if isinstance(v, str) else v.bit_length() // 64 if type(v) is int else 0)
        if isinstance(node, ast.List | ast.Tuple):
            parts = [size(e) for e in node.elts]
            return None if None in parts else 1 + sum(p for p in parts if p is not None)
        if isinstance(node, ast.BinOp):
            left, right = size(node.left), size(node.right)
            if isinstance(node.op, ast.Pow):
                for side in (node.left, node.right):
                    inner = side.operand if isinstance(side, ast.UnaryOp) else side
                    if isinstance(inner, ast.BinOp) and isinstance(inner.op, ast.Pow):
                        raise self.fail(node, "a power of a power (power tower) is not allowed")
                n = _int_constant(node.right)
                if n is not None and abs(n) > MAX_EXPONENT:
                    raise self.fail(node, f"exponent {n} too large (limit {MAX_EXPONENT})")
                base = _int_constant(node.left)
                if base is not None and n is not None and base.bit_length() * abs(n) > MAX_INT_BITS:
                    raise self.fail(node, f"power of about {base.bit_length() * abs(n)} bits is too large "
                                          f"(limit {MAX_INT_BITS} bits)")
                return None
            if isinstance(node.op, ast.Mod) and isinstance(node.left, ast.Constant) and isinstance(node.left.value, str):
                raise self.fail(node, "'%' formatting of strings is not allowed")
            if isinstance(node.op, ast.Mult):
                for seq, count in ((node.left, node.right), (node.right, node.left)):
                    n = _int_constant(count)
                    s = size(seq) if _is_sequence(seq) else None
                    if n is not None and s is not None:
                        built = (s - 1) * max(n, 0) + 1  # as the run-time check counts it
                        if built > MAX_RESULT:
                            raise self.fail(node, f"repetition would build about {built:,} elements "
                                                  f"(limit {MAX_RESULT:,})")
                        return built
                return None
            if isinstance(node.op, ast.Add) and left is not None and right is not None:
                if left + right > MAX_RESULT:
                    raise self.fail(node, f"concatenation would build about {left + right:,} elements "
                                          f"(limit {MAX_RESULT:,})")
                return left + right
            return None
        if isinstance(node, ast.Call):
            parts = [size(a) for a in node.args] + [size(k.value) for k in node.keywords]
            if isinstance(node.func, ast.Name) and node.func.id == "str" and len(parts) == 1 and parts[0] is not None:
                return 3 * parts[0]  # about three characters per element: "0, "
            return None
        for child in ast.iter_child_nodes(node):
            size(child)
        return None

    def _binop(self, node: ast.BinOp) -> Evaluator:
        name = type(node.op).__name__
        left, right = self.compile(node.left), self.compile(node.right)
        charged = _CHARGED_BINOPS.get(type(node.op))
        if charged is not None:
            self.charged = True
            budget = self.budget

            def binop(ctx: EvalContext) -> Any:
                try:
                    return charged(budget, left(ctx), right(ctx))
                except (ArithmeticError, TypeError, ValueError) as exc:
                    raise EvalError(f"{name}: {exc}") from None

            return binop
        op = _BINOPS.get(type(node.op))
        if op is None:
            raise self.fail(node, f"operator {name} is not allowed")

        def plain(ctx: EvalContext) -> Any:
            try:
                return op(left(ctx), right(ctx))
            except (ArithmeticError, TypeError, ValueError) as exc:
                raise EvalError(f"{name}: {exc}") from None

        return plain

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

            def compare(ctx: EvalContext) -> Any:
                try:
                    return fn(first(ctx), right(ctx))
                except TypeError as exc:  # '1 < "a"': a fault of the expression, not of petri
                    raise EvalError(str(exc)) from None

            return compare

        def chain(ctx: EvalContext) -> bool:
            left = first(ctx)
            try:
                for fn, comp in rest:
                    right = comp(ctx)
                    if not fn(left, right):
                        return False
                    left = right
            except TypeError as exc:
                raise EvalError(str(exc)) from None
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
        if builtin is not None and name in _CHARGED_BUILTINS:
            self.charged = True
            budget, sized = self.budget, _sized_builtin(name, builtin)

            def call_sized(ctx: EvalContext) -> Any:
                try:
                    return sized(budget, *[a(ctx) for a in args], **{k: v(ctx) for k, v in kwargs})
                except (ArithmeticError, TypeError, ValueError) as exc:
                    raise EvalError(f"{name}(): {exc}") from None

            return call_sized
        if builtin is not None:

            def call_builtin(ctx: EvalContext) -> Any:
                try:
                    return builtin(*[a(ctx) for a in args], **{k: v(ctx) for k, v in kwargs})
                except (ArithmeticError, TypeError, ValueError) as exc:
                    raise EvalError(f"{name}(): {exc}") from None

            return call_builtin
        self.uses.append(NameUse("function", name, *self._pos(node)))

        def call_host(ctx: EvalContext) -> Any:
            return ctx.call(
                name, tuple(a(ctx) for a in args), tuple((k, v(ctx)) for k, v in kwargs)
            )

        return call_host


def _int_constant(node: ast.AST) -> int | None:
    """The integer a node is when the text fixes it (``3``, ``-3``), else ``None``."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        n = _int_constant(node.operand)
        return None if n is None else (-n if isinstance(node.op, ast.USub) else n)
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    return None


def _is_sequence(node: ast.AST) -> bool:
    """Whether a node builds a string, list or tuple (what ``*`` repeats)."""
    if isinstance(node, ast.List | ast.Tuple):
        return True
    if isinstance(node, ast.Constant):
        return isinstance(node.value, str)
    if isinstance(node, ast.Call):
        return isinstance(node.func, ast.Name) and node.func.id == "str"
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult | ast.Add):
        return _is_sequence(node.left) or _is_sequence(node.right)
    return False
