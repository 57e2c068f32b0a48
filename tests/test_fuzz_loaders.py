"""Fuzzing the loaders (hypothesis): whatever the bytes, only the project's own error types come out.

Over the YAML loader (:mod:`petri.yamlpos`), the net reader, the cell loader, the PNML reader,
the bus codec (every message type, its valid encoding mutated) and the model loader (a shipped
model directory with its files mutated). Each property also checks that the limits hold: no
loader hands back more initial tokens, nesting or data than :mod:`petri.limits` allows.
Bounded to seconds each (``max_examples``, ``deadline``); derandomized so a failure repeats.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import classifiers
from bus.codec import decode_any
from bus.errors import MessageError
from bus.testing import sample_messages
from classifiers.errors import ClassifierError
from controller.cellfile import CellError, load_cell
from fastcell import shipped_cell_text
from petri import limits
from petri.errors import NetError
from petri.pnml import loads_pnml
from petri.yaml_io import read_yaml
from petri.yamlpos import YamlError, loads_located

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "models" / "pih_single_arm" / "threshold_orientation"
NET_TEXT = (ROOT / "cells" / "nets" / "pih_insert.yaml").read_text()
CELL_TEXT = shipped_cell_text()

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

#: YAML punctuation and the constructs the probes used, so mutations reach the parser's corners
YAML_BITS = ["&a ", "*a", "<<: ", "!!python/object:os.system ", "!!binary ", "[", "]", "{", "}", ": ", "- ",
             "\n", "  ", "'", '"', "|\n  ", ">\n  ", "? ", "%YAML 1.1\n", "---\n", "...\n", "\t", "#", ",",
             "tokens: 1000000000000", "file: /etc/passwd", "file: ../../../etc/passwd", "\x00", "\ufeff", "\udcff"]


@st.composite
def mutated_text(draw: st.DrawFn, base: str) -> str:
    """``base`` with a few slices replaced by YAML fragments or random text."""
    text = base
    for _ in range(draw(st.integers(1, 6))):
        at = draw(st.integers(0, len(text)))
        cut = draw(st.integers(0, 40))
        piece = draw(st.one_of(st.sampled_from(YAML_BITS), st.text(max_size=20)))
        text = text[:at] + piece + text[at + cut:]
    return text


@st.composite
def mutated_bytes(draw: st.DrawFn, base: bytes) -> bytes:
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 8))):
        kind = draw(st.sampled_from(["flip", "cut", "insert", "truncate"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "cut":
            del data[at:at + draw(st.integers(1, 16))]
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        else:
            del data[at:]
    return bytes(data)


def depth(value: object) -> int:
    if isinstance(value, dict):
        return 1 + max((depth(v) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((depth(v) for v in value), default=0)
    return 1


# -- YAML, nets, cells ---------------------------------------------------------------------------------


@FUZZ
@given(st.one_of(mutated_text(NET_TEXT), mutated_text(CELL_TEXT), st.text(max_size=300)))
def test_yamlpos_raises_only_yaml_errors(text: str) -> None:
    try:
        located = loads_located(text, "f.yaml")
    except YamlError as exc:
        assert str(exc).startswith("f.yaml:")
        return
    assert depth(located.data) <= limits.limit("YAML_DEPTH")


@FUZZ
@given(mutated_text(NET_TEXT))
def test_the_net_reader_raises_nothing_and_stays_within_the_limits(text: str) -> None:
    net, problems = read_yaml(text, "n.yaml", ROOT / "cells" / "nets")
    assert all(isinstance(p, NetError) for p in problems)
    assert all(str(p).startswith(("n.yaml", str(ROOT / "cells" / "nets"))) for p in problems), problems
    if net is not None:
        tokens = sum(len(p.initial) for p in net.places.values())
        assert tokens <= limits.limit("TOKENS")


@FUZZ
@given(mutated_text(CELL_TEXT))
def test_the_cell_loader_raises_only_cell_errors(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    d = tmp_path_factory.mktemp("cell", numbered=True)
    path = d / "cell.yaml"
    path.write_text(text, errors="surrogatepass") if "\udcff" not in text else path.write_bytes(
        text.encode("utf-8", "surrogateescape"))
    try:
        load_cell(path)
    except CellError as exc:
        assert all(p.startswith(str(path)) for p in exc.problems), exc.problems


# -- PNML ------------------------------------------------------------------------------------------


PNML_TEXT = (b'<?xml version="1.0"?>\n<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
             b'<net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="g">'
             b'<place id="p"><name><text>P</text></name><initialMarking><text>2</text></initialMarking></place>'
             b'<transition id="t"/><arc id="a" source="p" target="t"><inscription><text>1</text></inscription></arc>'
             b'</page></net></pnml>\n')


@FUZZ
@given(st.one_of(mutated_bytes(PNML_TEXT), st.binary(max_size=200)))
def test_the_pnml_reader_raises_only_net_errors(data: bytes) -> None:
    try:
        net = loads_pnml(data, "n.pnml")
    except NetError as exc:
        assert str(exc).startswith("n.pnml")
        return
    assert sum(len(p.initial) for p in net.places.values()) <= limits.limit("TOKENS")


# -- the bus codec ---------------------------------------------------------------------------------


SAMPLES = [m.encode() for m in sample_messages()]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.one_of(st.sampled_from(SAMPLES).flatmap(mutated_bytes), st.binary(max_size=64)))
def test_the_codec_raises_only_message_errors(data: bytes) -> None:
    with contextlib.suppress(MessageError):  # anything else fails the test
        decode_any(data)


def test_every_message_type_is_fuzzed() -> None:
    types = {type(m).__name__ for m in sample_messages()}
    from bus.codec import BINARY_TYPES, JSON_TYPES

    assert types == {c.__name__ for c in (*BINARY_TYPES.values(), *JSON_TYPES.values())}


# -- model directories -------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.sampled_from(["model.json", "weights.npz", "weights.npz+sha"]), st.data())
def test_the_model_loader_raises_only_classifier_errors(
        tmp_path_factory: pytest.TempPathFactory, target: str, data: st.DataObject) -> None:
    d = tmp_path_factory.mktemp("model", numbered=True) / "m"
    shutil.copytree(MODEL, d)
    name = target.split("+")[0]
    blob = data.draw(mutated_bytes((d / name).read_bytes()))
    (d / name).write_bytes(blob)
    if target.endswith("+sha"):  # past the hash check: the arrays themselves are hostile
        meta = json.loads((d / "model.json").read_text())
        meta["weights"]["sha256"] = hashlib.sha256(blob).hexdigest()
        (d / "model.json").write_text(json.dumps(meta))
    try:
        model = classifiers.load(d)
    except ClassifierError as exc:
        assert str(d) in str(exc), str(exc)
        return
    for value in model._weights().values():
        a = np.asarray(value)
        assert a.dtype.kind != "f" or not np.isnan(a).any()
