"""Safe YAML loading that remembers the line of every mapping key, for located errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


class SimConfigError(ValueError):
    """A bad cell file or a bad runtime parameter: one line naming the file, line and key."""


class LineDict(dict):
    """A dict from YAML that knows the (1-based) line of each of its keys."""

    lines: dict[str, int]


class _LineLoader(yaml.SafeLoader):
    """SafeLoader whose mappings are :class:`LineDict` (nothing beyond safe_load is allowed)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> LineDict:  # type: ignore[override]
        out = LineDict()
        out.lines = {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=deep)
            if not isinstance(key, str | int | float | bool):
                raise yaml.constructor.ConstructorError(
                    None, None, "mapping keys must be scalars", key_node.start_mark
                )
            if key in out:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            out[key] = self.construct_object(value_node, deep=deep)
            out.lines[str(key)] = key_node.start_mark.line + 1
        return out


_LineLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
    lambda loader, node: loader.construct_mapping(node, deep=True),
)


def load_yaml(path: str | Path) -> Any:
    """Load ``path`` with safe semantics; any failure is a one-line :class:`SimConfigError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SimConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SimConfigError(f"{path}: not UTF-8 text") from None
    # _LineLoader is a SafeLoader: only plain YAML types are constructed
    loader = _LineLoader(text)
    try:
        return loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise SimConfigError(f"{path}{line}: invalid YAML: {exc.problem or exc.context}") from None
    except yaml.YAMLError as exc:
        raise SimConfigError(f"{path}: invalid YAML: {exc}") from None
    finally:
        loader.dispose()
