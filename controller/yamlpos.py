"""YAML with positions: plain data plus the line and column of every key and value.

The cell file is checked against a schema after loading; for an error to say
``FILE:LINE:COL`` we keep, for every path into the data (``("skills", "approach",
"params", "f_max")``), where its value was written. Loading is ``yaml.SafeLoader``-level:
only plain YAML types are constructed; duplicate keys are errors (PyYAML would keep the last).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

Path_ = tuple[str | int, ...]


class YamlError(ValueError):
    """A YAML file that does not parse: ``FILE:LINE:COL: message``."""

    def __init__(self, file: str, line: int, col: int, message: str) -> None:
        super().__init__(f"{file}:{line}:{col}: {message}")
        self.file, self.line, self.col, self.message = file, line, col, message


@dataclass
class Located:
    """Loaded data with the position of each path (1-based line and column)."""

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


def load_located(path: str | Path) -> Located:
    """Read ``path``; raise :class:`YamlError` (with position) or ``OSError``."""
    text = Path(path).read_text(encoding="utf-8")
    return loads_located(text, str(path))


def loads_located(text: str, file: str = "<string>") -> Located:
    """Parse YAML ``text`` into :class:`Located` data."""
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        raise YamlError(file, line, col, str(exc.problem or exc.context)) from None
    finally:
        loader.dispose()
    out = Located(file, None)
    out.data = {} if root is None else _build(root, (), out, loader)
    return out


_PLAIN = {"tag:yaml.org,2002:map", "tag:yaml.org,2002:seq"}


def _build(node: yaml.Node, path: Path_, out: Located, loader: yaml.SafeLoader) -> Any:
    out.positions[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode | yaml.SequenceNode) and node.tag not in _PLAIN:
        raise YamlError(out.file, node.start_mark.line + 1, node.start_mark.column + 1,
                        f"tag {node.tag!r} is not allowed (plain YAML only)")
    if isinstance(node, yaml.MappingNode):
        result: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise YamlError(out.file, key_node.start_mark.line + 1, key_node.start_mark.column + 1,
                                "merge keys (<<) are not supported; write the keys out")
            if not isinstance(key_node, yaml.ScalarNode):
                raise YamlError(out.file, key_node.start_mark.line + 1, key_node.start_mark.column + 1,
                                "keys must be plain strings")
            # keys stay strings: YAML 1.1 would turn ``on:`` into True
            key = str(key_node.value)
            if key in result:
                raise YamlError(out.file, key_node.start_mark.line + 1, key_node.start_mark.column + 1,
                                f"duplicate key {key!r}")
            out.key_positions[(*path, key)] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            result[key] = _build(value_node, (*path, key), out, loader)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [_build(item, (*path, i), out, loader) for i, item in enumerate(node.value)]
    try:
        return loader.construct_object(node, deep=True)
    except yaml.constructor.ConstructorError as exc:
        raise YamlError(out.file, node.start_mark.line + 1, node.start_mark.column + 1,
                        str(exc.problem)) from None
