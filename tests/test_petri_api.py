"""The package's public API: load by extension, lazy analysis, exports."""

from __future__ import annotations

from pathlib import Path

import pytest

import petri


def test_load_dispatches_by_extension(tmp_path: Path) -> None:
    (tmp_path / "n.yml").write_text("net: n\nplaces: {a: {tokens: 1}}\n")
    assert petri.load(tmp_path / "n.yml").places["a"].initial == [{}]
    with pytest.raises(petri.NetError, match="unknown net file type"):
        petri.load(tmp_path / "n.json")


def test_reachability_is_exported_lazily() -> None:
    assert callable(petri.reachability)
    with pytest.raises(AttributeError):
        _ = petri.no_such_thing  # type: ignore[attr-defined]


def test_all_names_exist() -> None:
    for name in petri.__all__:
        assert getattr(petri, name) is not None
