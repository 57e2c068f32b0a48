"""The one position-tracking YAML loader (petri.yamlpos): safe_load-level data, positions of
every key and value, one located error type, and the documents it refuses."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from petri import NetError
from petri.model import SourcePos
from petri.yaml_io import read_yaml
from petri.yamlpos import MAX_DEPTH, MAX_EXPANDED, YamlError, compose, load_located, loads_located

DOC = """\
cell: c1
skills:
  approach: {type: move_max, params: {f_max: 10}}
list:
  - a
  - "quoted"
"""


def test_data_and_positions_of_keys_and_values() -> None:
    got = loads_located(DOC, "c.yaml")
    assert got.data == {"cell": "c1", "skills": {"approach": {"type": "move_max", "params": {"f_max": 10}}},
                        "list": ["a", "quoted"]}
    assert got.where(("skills", "approach", "params", "f_max")) == "c.yaml:3:46"
    assert got.where(("skills", "approach", "params", "f_max"), key=True) == "c.yaml:3:39"
    assert got.where(("list", 1)) == "c.yaml:6:5"
    # a path never written points at its nearest written ancestor
    assert got.where(("skills", "approach", "params", "missing")) == "c.yaml:3:38"
    assert got.where(("nowhere",)) == "c.yaml:1:1"


def test_the_data_is_what_safe_load_gives() -> None:
    text = "a: 1\nb: 2.5\nc: [true, null, '3']\nd: 2026-01-02\ne: {f: [1, {g: h}]}\n'on': x\n"
    assert loads_located(text).data == yaml.safe_load(text)


def test_yaml_keys_stay_strings() -> None:
    assert loads_located("on: 1\nyes: 2\n3: x\n").data == {"on": 1, "yes": 2, "3": "x"}


def test_empty_document_is_an_empty_mapping() -> None:
    assert loads_located("# nothing\n").data == {}


def _error(text: str) -> YamlError:
    with pytest.raises(YamlError) as info:
        loads_located(text, "c.yaml")
    return info.value


@pytest.mark.parametrize(
    ("text", "where", "words"),
    [
        ("a: 1\nb:\n  c: 2\n  c: 3\n", "c.yaml:4:3", "duplicate key 'c' (first at line 3)"),
        ("x: !!python/object/apply:os.system ['true']\n", "c.yaml:1:4", "is not allowed (plain YAML data only)"),
        ("x: !!binary aGVsbG8=\n", "c.yaml:1:4", "tag tag:yaml.org,2002:binary is not allowed"),
        ("x: !!set {a, b}\n", "c.yaml:1:4", "tag tag:yaml.org,2002:set is not allowed"),
        ("x: !custom 1\n", "c.yaml:1:4", "tag !custom is not allowed"),
        ("[a, b]: 1\n", "c.yaml:1:1", "keys must be plain strings, not a list"),
        ("~: 1\n", "c.yaml:1:1", "keys must be plain strings, not null"),
        ("a: [1, 2\n", "c.yaml:2:1", "YAML syntax error: expected ',' or ']'"),
        ("a: 1\n---\nb: 2\n", "c.yaml:2:1", "YAML syntax error: expected a single document"),
        ("a: \x07\n", "c.yaml:1:4", "YAML error: special characters are not allowed"),
        ("a: &x [1, *x]\n", "c.yaml:1:4", "recursive alias"),
        ("a: &x {b: {c: *x}}\n", "c.yaml:1:4", "recursive alias"),
        ("base: &b 1\nm: {<<: *b}\n", "c.yaml:2:5", "a merge key (<<) takes a mapping or a list of mappings"),
    ],
)
def test_problems_are_one_located_error(text: str, where: str, words: str) -> None:
    e = _error(text)
    assert str(e).startswith(where + ": "), str(e)
    assert words in str(e)
    assert isinstance(e, NetError) and isinstance(e, ValueError)  # the one error type, both ways
    assert "\n" not in str(e)


def test_merge_keys_follow_the_yaml_rules() -> None:
    text = (
        "a: &a {x: 1, y: 1}\n"
        "b: &b {x: 2, z: 2}\n"
        "m: {<<: [*a, *b], y: 3}\n"  # own key wins, then the first merged mapping
        "n:\n  <<: *a\n  x: 9\n"
    )
    got = loads_located(text, "c.yaml")
    assert got.data["m"] == {"x": 1, "y": 3, "z": 2} == yaml.safe_load(text)["m"]
    assert got.data["n"] == {"x": 9, "y": 1}
    assert got.where(("m", "z")) == "c.yaml:2:17"  # a merged value is where it was written
    assert got.where(("m", "y")) == "c.yaml:3:22"


def test_a_merged_key_the_mapping_writes_is_no_duplicate_in_a_net() -> None:
    net, problems = read_yaml("net: n\nplaces:\n  a: &d {tokens: 1, capacity: 4}\n  b: {<<: *d, tokens: 2}\n", "n.yaml")
    assert problems == []
    assert net is not None and (net.places["b"].initial_count, net.places["b"].capacity) == (2, 4)


def test_an_alias_bomb_is_refused_quickly() -> None:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):  # 10**9 nodes once expanded
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    start = time.perf_counter()
    e = _error("\n".join(lines) + "\n")
    assert f"aliases expand to more than {MAX_EXPANDED:,} nodes" in str(e)
    assert time.perf_counter() - start < 10  # not a hang; the figure is generous for a loaded machine


def test_shared_aliases_within_the_budget_load() -> None:
    text = "a: &a [1, 2, 3]\n" + "".join(f"k{i}: *a\n" for i in range(100))
    assert loads_located(text).data["k99"] == [1, 2, 3]


def test_deep_nesting_is_refused() -> None:
    ok = "x: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1) + "\n"
    assert loads_located(ok).data["x"]
    for depth in (MAX_DEPTH + 1, 5000):  # 5000: deeper than PyYAML's own recursion can go
        e = _error("x: " + "[" * depth + "]" * depth + "\n")
        assert f"nested deeper than {MAX_DEPTH} levels" in str(e)


def test_files(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(DOC)
    got = load_located(path)
    assert got.file == str(path) and got.data["cell"] == "c1"
    path.write_bytes("a: 1\nb: é".encode() + b" caf\xe9\n")
    with pytest.raises(YamlError, match=r"c\.yaml:2:9: not UTF-8 text \(byte 0xe9\)"):
        load_located(path)  # the column counts characters, not bytes
    with pytest.raises(OSError):
        load_located(tmp_path / "missing.yaml")


def test_text_positions_skip_quotes_and_block_indicators() -> None:
    doc = compose('a: "x"\nb: |\n\n  text\n', "c.yaml")
    assert doc.root is not None
    (_ka, va), (_kb, vb) = doc.pairs(doc.root)
    assert doc.pos(va) == SourcePos("c.yaml", 1, 4) and doc.text_pos(va) == SourcePos("c.yaml", 1, 5)
    assert doc.text_pos(vb) == SourcePos("c.yaml", 4, 3)


def test_net_reader_shares_the_refusals() -> None:
    _net, problems = read_yaml("net: n\nplaces: &p {a: {tokens: [{x: *p}]}}\n", "n.yaml")
    assert [str(p) for p in problems] == ["n.yaml:2:9: this collection contains an alias of itself (recursive alias)"]


# -- property: whatever safe_load reads of plain data, we read the same ------------------------

keys = st.text(st.characters(codec="utf-8", categories=["L", "N"]), min_size=1, max_size=6)
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9), st.floats(allow_nan=False),
                    st.text(st.characters(codec="utf-8", categories=["L", "N", "P", "Zs"]), max_size=8))
data = st.recursive(scalars, lambda kids: st.lists(kids, max_size=3) | st.dictionaries(keys, kids, max_size=3),
                    max_leaves=12)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(keys, data, max_size=4))
def test_agrees_with_safe_load(value: dict[str, object]) -> None:
    text = yaml.safe_dump(value, allow_unicode=True)
    assert loads_located(text).data == yaml.safe_load(text)
