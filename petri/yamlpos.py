"""YAML with positions: ``yaml.safe_load``-level data plus the ``FILE:LINE:COL`` of every key
and value. The one position-tracking YAML loader of petricell: the net reader
(:mod:`petri.yaml_io`) walks its :class:`YamlDocument` nodes, the cell file
(``controller.cellfile``) checks :class:`Located` data against a schema.

What it accepts is what ``yaml.safe_load`` accepts, with these differences, each for a clear
error rather than a silent surprise:

* duplicate keys in a mapping are errors (``safe_load`` keeps the last one);
* keys stay the text written: ``on:`` is the string ``"on"``, not ``True`` (YAML 1.1), and a
  key must be a scalar other than null;
* only plain data tags are constructed (:data:`SAFE_TAGS`: no ``!!python/...``, no
  ``!!binary``, ``!!set`` or application tags);
* merge keys (``<<: *anchor``) follow the YAML merge rules (the mapping's own keys win, then
  the first merged mapping), and a recursive alias, an alias expansion above
  :data:`MAX_EXPANDED` nodes (a "billion laughs" document) or nesting deeper than
  :data:`MAX_DEPTH` is refused at load instead of recursing without end;
* a file is read with :func:`petri.limits.read_bounded`: at most ``YAML_BYTES`` (4 MiB by
  default), a regular file unless the path was given explicitly on the command line.

The limits are :mod:`petri.limits`' (``YAML_DEPTH``, ``YAML_ALIAS_NODES``, ``YAML_BYTES``),
read when a document is loaded, so ``PETRICELL_LIMIT_...`` overrides apply.

Every problem is a :class:`YamlError`: a :class:`~petri.errors.NetError` (petri's one error
type) and a ``ValueError``, whose ``str()`` is ``FILE:LINE:COL: message``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from petri import limits
from petri.errors import NetError
from petri.model import SourcePos

STR_TAG = "tag:yaml.org,2002:str"
INT_TAG = "tag:yaml.org,2002:int"
FLOAT_TAG = "tag:yaml.org,2002:float"
NULL_TAG = "tag:yaml.org,2002:null"
MERGE_TAG = "tag:yaml.org,2002:merge"

#: the only tags constructed: plain YAML data
SAFE_TAGS = frozenset(
    f"tag:yaml.org,2002:{t}" for t in ("str", "int", "float", "bool", "null", "seq", "map", "timestamp")
)

#: nodes a document may stand for once its aliases are expanded, beyond the ones it spells out
#: (the default of ``YAML_ALIAS_NODES``)
MAX_EXPANDED = limits.DEFAULTS["YAML_ALIAS_NODES"]
#: deepest nesting of collections (the default of ``YAML_DEPTH``)
MAX_DEPTH = limits.DEFAULTS["YAML_DEPTH"]

Path_ = tuple[str | int, ...]


class YamlError(NetError, ValueError):
    """A YAML document that cannot be loaded: ``FILE:LINE:COL: message``."""

    def __init__(self, file: str, line: int, col: int, message: str) -> None:
        super().__init__(message, SourcePos(file, line, col))
        self.line, self.col = line, col


class PosLoader(yaml.SafeLoader):
    """The loader: a ``yaml.SafeLoader`` whose node graph we keep and walk ourselves."""

    max_depth = MAX_DEPTH
    _depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:  # type: ignore[override]
        # PyYAML composes recursively: stop at the limit, at the collection that passes it,
        # rather than at Python's recursion limit with no position
        self._depth += 1
        try:
            if self._depth > self.max_depth:
                event = self.peek_event()
                raise _TooDeep(event.start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _TooDeep(Exception):
    def __init__(self, mark: yaml.Mark) -> None:
        self.mark = mark


def _pos_of_mark(file: str, mark: yaml.Mark | None) -> tuple[str, int, int]:
    return (file, mark.line + 1, mark.column + 1) if mark is not None else (file, 1, 1)


def _line_col(text: str, index: int) -> tuple[int, int]:
    line = text.count("\n", 0, index) + 1
    return line, index - (text.rfind("\n", 0, index) + 1) + 1


def compose(text: str, file: str = "<string>") -> YamlDocument:
    """Parse one YAML document into its node graph; raise :class:`YamlError`."""
    loader: PosLoader | None = None
    depth = limits.limit("YAML_DEPTH")
    try:
        loader = PosLoader(text)  # the reader checks the characters here
        loader.max_depth = depth
        root = loader.get_single_node()
    except _TooDeep as exc:
        raise YamlError(*_pos_of_mark(file, exc.mark), f"nested deeper than {depth} levels") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        what = exc.problem or exc.context
        if exc.context and exc.problem and exc.problem.startswith("but "):  # "but found another document"
            what = f"{exc.context}, {exc.problem}"
        raise YamlError(*_pos_of_mark(file, mark), f"YAML syntax error: {what}") from None
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow
        raise YamlError(file, *_line_col(text, exc.position), f"YAML error: {exc.reason}") from None
    except yaml.YAMLError as exc:
        raise YamlError(file, 1, 1, f"YAML error: {exc}") from None
    except RecursionError:  # only if YAML_DEPTH was raised above what Python's stack allows
        raise YamlError(file, 1, 1, f"YAML error: nested deeper than this Python can read (limit {depth})") from None
    finally:
        if loader is not None:
            loader.dispose()
    assert loader is not None
    doc = YamlDocument(file, root, text, loader)
    if root is not None:
        doc.check_graph()
    return doc


def read_text(path: str | Path, explicit: bool = False) -> str:
    """The text of ``path``; raises ``OSError``, or :class:`YamlError` if it is not UTF-8,
    above the ``YAML_BYTES`` limit or (unless ``explicit``: a path given on the command
    line) not a regular file."""
    try:
        data = limits.read_bounded(path, limits.limit("YAML_BYTES"), "the file", explicit)
    except limits.LimitError as exc:
        raise YamlError(str(path), 1, 1, exc.message) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        before = data[: exc.start].decode("utf-8")  # valid up to the first bad byte
        line, col = _line_col(before, len(before))
        raise YamlError(str(path), line, col, f"not UTF-8 text (byte 0x{data[exc.start]:02x})") from None


class YamlDocument:
    """A composed document: its root node (None when empty) and how to read its nodes."""

    def __init__(self, file: str, root: yaml.Node | None, text: str, loader: PosLoader) -> None:
        self.file = file
        self.root = root
        self.lines = text.splitlines()
        self._loader = loader  # constructs scalars only; the stream is already consumed

    # -- positions -----------------------------------------------------------------------

    def pos(self, node: yaml.Node) -> SourcePos:
        """Where ``node`` starts."""
        return SourcePos(self.file, node.start_mark.line + 1, node.start_mark.column + 1)

    def text_pos(self, node: yaml.Node) -> SourcePos:
        """Where a scalar's text starts: after its opening quote, or on the first non-blank
        line of a block scalar (``|``, ``>``); elsewhere where the node starts."""
        pos = self.pos(node)
        if isinstance(node, yaml.ScalarNode) and node.style in ("'", '"'):
            return SourcePos(pos.file, pos.line, pos.col + 1)
        if isinstance(node, yaml.ScalarNode) and node.style in ("|", ">"):
            for row in range(node.start_mark.line + 1, len(self.lines)):
                line = self.lines[row]
                if line.strip():
                    return SourcePos(pos.file, row + 1, len(line) - len(line.lstrip()) + 1)
        return pos

    def error(self, node: yaml.Node, message: str) -> YamlError:
        """A :class:`YamlError` located at ``node``."""
        pos = self.pos(node)
        return YamlError(pos.file, pos.line, pos.col, message)

    # -- reading nodes ---------------------------------------------------------------------

    def value(self, node: yaml.ScalarNode) -> Any:
        """The value of a plain scalar (``safe_load``'s); :class:`YamlError` for other tags."""
        if node.tag not in SAFE_TAGS:
            raise self.error(node, f"tag {node.tag} is not allowed (plain YAML data only)")
        try:
            return self._loader.construct_object(node, deep=True)
        except yaml.constructor.ConstructorError as exc:
            raise self.error(node, str(exc.problem)) from None

    def pairs(self, node: yaml.MappingNode) -> list[tuple[yaml.Node, yaml.Node]]:
        """The (key, value) nodes of a mapping with merge keys resolved: merged entries first
        (the first merged mapping wins), then the mapping's own, in order. A key written twice
        in the mapping itself is kept twice, for the caller to report; a merged key the
        mapping also writes is dropped (the mapping's own wins)."""
        own: list[tuple[yaml.Node, yaml.Node]] = []
        merged: list[tuple[yaml.Node, yaml.Node]] = []
        for key_node, value_node in node.value:
            if key_node.tag != MERGE_TAG:
                own.append((key_node, value_node))
                continue
            sources = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
            for source in sources:
                if not isinstance(source, yaml.MappingNode):
                    raise self.error(key_node, "a merge key (<<) takes a mapping or a list of mappings")
                merged += self.pairs(source)
        if not merged:
            return own
        written = {k.value for k, _v in own if isinstance(k, yaml.ScalarNode)}
        out: list[tuple[yaml.Node, yaml.Node]] = []
        for key_node, value_node in merged:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            if key not in written:
                written.add(key)
                out.append((key_node, value_node))
        return out + own

    def key(self, node: yaml.Node) -> str:
        """A mapping key's text; :class:`YamlError` unless it is a non-null scalar."""
        if not isinstance(node, yaml.ScalarNode) or (node.tag == NULL_TAG and node.style is None):
            raise self.error(node, f"keys must be plain strings, not {describe(node)}")
        return str(node.value)

    # -- the whole graph -------------------------------------------------------------------

    def check_graph(self) -> None:
        """Refuse recursive aliases, alias bombs and deep nesting before anyone walks the
        graph (each would make a recursive walker loop or blow up)."""
        assert self.root is not None
        max_depth, max_expanded = limits.limit("YAML_DEPTH"), limits.limit("YAML_ALIAS_NODES")
        expanded: dict[int, int] = {}  # id(node) -> nodes it stands for
        active: set[int] = set()
        distinct = 0
        # iterative post-order walk: (node, depth, children left to visit)
        stack: list[tuple[yaml.Node, int, list[yaml.Node] | None]] = [(self.root, 1, None)]
        while stack:
            node, depth, todo = stack.pop()
            key = id(node)
            if todo is None:
                if key in expanded:
                    continue
                if key in active:
                    raise self.error(node, "this collection contains an alias of itself (recursive alias)")
                if depth > max_depth:
                    raise self.error(node, f"nested deeper than {max_depth} levels")
                children = _children(node)
                if not children:
                    expanded[key] = 1
                    distinct += 1
                    continue
                active.add(key)
                distinct += 1
                stack.append((node, depth, children))
                stack.extend((child, depth + 1, None) for child in reversed(children))
                continue
            total = 1 + sum(expanded[id(child)] for child in todo)
            if total > distinct + max_expanded:
                raise self.error(node, f"aliases expand to more than {max_expanded:,} nodes")
            expanded[key] = total
            active.discard(key)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def describe(node: yaml.Node) -> str:
    """What a node is, for messages: ``a mapping``, ``a list``, ``null``, ``the scalar 'x'``."""
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    if node.tag == NULL_TAG:
        return "null"
    return f"the scalar {node.value!r}"


# -- plain data with positions -------------------------------------------------------------------


@dataclass
class Located:
    """Loaded data with the position of each path into it (1-based line and column):
    ``positions[("skills", "approach", "params", "f_max")]`` is where that value was written,
    ``key_positions[...]`` where its key was."""

    file: str
    data: Any
    positions: dict[Path_, tuple[int, int]] = field(default_factory=dict)
    key_positions: dict[Path_, tuple[int, int]] = field(default_factory=dict)

    def where(self, path: Path_, key: bool = False) -> str:
        """``FILE:LINE:COL`` of ``path`` (its key with ``key=True``), or of its nearest
        ancestor that was written down."""
        table = self.key_positions if key else self.positions
        for n in range(len(path), -1, -1):
            sub = tuple(path[:n])
            if sub in table:
                line, col = table[sub]
                return f"{self.file}:{line}:{col}"
            if sub in self.positions:
                line, col = self.positions[sub]
                return f"{self.file}:{line}:{col}"
        return f"{self.file}:1:1"


def loads_located(text: str, file: str = "<string>") -> Located:
    """Parse YAML ``text`` into :class:`Located` data (an empty document is ``{}``); raise
    :class:`YamlError` at the first problem."""
    doc = compose(text, file)
    out = Located(file, None)
    out.data = {} if doc.root is None else _build(doc, doc.root, (), out)
    return out


def load_located(path: str | Path, explicit: bool = False) -> Located:
    """Read ``path`` into :class:`Located` data; raise :class:`YamlError` (with position,
    also for text that is not UTF-8; a file above the limits or, unless ``explicit``, not a
    regular file) or ``OSError``."""
    return loads_located(read_text(path, explicit), str(path))


def _build(doc: YamlDocument, node: yaml.Node, path: Path_, out: Located) -> Any:
    out.positions[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if node.tag not in SAFE_TAGS:
        raise doc.error(node, f"tag {node.tag} is not allowed (plain YAML data only)")
    if isinstance(node, yaml.MappingNode):
        result: dict[str, Any] = {}
        first_line: dict[str, int] = {}
        for key_node, value_node in doc.pairs(node):
            key = doc.key(key_node)
            if key in result:
                raise doc.error(key_node, f"duplicate key {key!r} (first at line {first_line[key]})")
            first_line[key] = key_node.start_mark.line + 1
            out.key_positions[(*path, key)] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            result[key] = _build(doc, value_node, (*path, key), out)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [_build(doc, item, (*path, i), out) for i, item in enumerate(node.value)]
    return doc.value(node)
