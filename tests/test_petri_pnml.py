"""PNML import/export: P/T nets (grammar ptnet 2009), petricell extensions, located errors."""

from __future__ import annotations

import gzip
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from petri.errors import NetError
from petri.model import Arc, ArcKind, Net, Place, Transition
from petri.pnml import dump_pnml, load_pnml, loads_pnml, save_pnml

MODELS = Path(__file__).resolve().parent / "data" / "mcc" / "models"

SMALL = """<?xml version="1.0"?>
<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">
  <net id="demo" type="http://www.pnml.org/version-2009/grammar/ptnet">
    <name><text>Demo net</text></name>
    <toolspecific tool="SomeEditor" version="2"><layout><whatever x="1"/></layout></toolspecific>
    <page id="top">
      <place id="p1">
        <name><graphics><offset x="0" y="0"/></graphics><text>ready</text></name>
        <initialMarking><text> 3 </text></initialMarking>
        <graphics><position x="10" y="10"/></graphics>
      </place>
      <page id="inner">
        <place id="p2"/>
        <transition id="t1"><name><text>go</text></name>
          <toolspecific tool="SomeEditor" version="2"><priority value="9"/></toolspecific>
        </transition>
      </page>
      <arc id="a1" source="p1" target="t1"><inscription><text>2</text></inscription></arc>
      <arc id="a2" source="t1" target="p2"/>
    </page>
  </net>
</pnml>
"""


def test_reads_places_transitions_weights_names_across_pages() -> None:
    net = loads_pnml(SMALL, source="demo.pnml")
    assert net.id == "demo"
    assert list(net.places) == ["p1", "p2"]
    assert net.places["p1"].name == "ready"
    assert net.places["p1"].initial_count == 3
    assert net.places["p2"].initial_count == 0
    assert net.places["p2"].name is None
    t = net.transitions["t1"]
    assert t.name == "go"
    assert [(a.place, a.weight, a.kind) for a in t.inputs] == [("p1", 2, ArcKind.NORMAL)]
    assert [(a.place, a.weight) for a in t.outputs] == [("p2", 1)]
    assert t.priority == 0  # other tools' toolspecific content is skipped
    assert net.places["p1"].pos is not None and net.places["p1"].pos.line == 7


def test_reads_an_mcc_model() -> None:
    net = load_pnml(MODELS / "ResAllocation-PT-R003C002.pnml.gz")
    assert net.id == "ResAllocation-PT-R003C002"
    # figures counted in the file with grep
    assert len(net.places) == 12 and len(net.transitions) == 8
    assert sum(len(t.inputs) + len(t.outputs) for t in net.transitions.values()) == 30
    assert sum(p.initial_count for p in net.places.values()) == 6
    assert net.places["p_0_0"].name == "p_0_0"
    assert net.source is not None and net.source.endswith(".pnml.gz")


@pytest.mark.parametrize("model", ["Peterson-PT-2", "SatelliteMemory-PT-X00100Y0003", "BART-PT-002"])
def test_mcc_models_round_trip(model: str) -> None:
    net = load_pnml(MODELS / f"{model}.pnml.gz")
    assert loads_pnml(dump_pnml(net)) == net


def test_save_and_load_plain_and_gzip(tmp_path: Path) -> None:
    net = loads_pnml(SMALL)
    for name in ("n.pnml", "n.pnml.gz"):
        save_pnml(net, tmp_path / name)
        assert load_pnml(tmp_path / name) == net
    assert gzip.decompress((tmp_path / "n.pnml.gz").read_bytes()).startswith(b"<?xml")


def test_petricell_extensions_round_trip() -> None:
    net = Net(
        id="ext",
        places={
            "a": Place("a", initial=[{}]),
            "b": Place("b", capacity=2),
            "c": Place("c", final="done"),
        },
        transitions={
            "t": Transition(
                "t",
                inputs=[Arc("a")],
                outputs=[Arc("b", 2), Arc("c")],
                inhibitors=[Arc("c", 1, ArcKind.INHIBITOR)],
                reads=[Arc("b", 1, ArcKind.READ)],
            )
        },
    )
    text = dump_pnml(net)
    assert 'tool="petricell"' in text
    assert loads_pnml(text) == net


def _err(text: str) -> NetError:
    with pytest.raises(NetError) as info:
        loads_pnml(text, source="bad.pnml")
    return info.value


def test_malformed_xml_has_line_and_column() -> None:
    e = _err('<?xml version="1.0"?>\n<pnml>\n  <net id="x">\n  </pnm>\n')
    assert e.pos is not None and (e.pos.file, e.pos.line) == ("bad.pnml", 4)
    assert str(e).startswith("bad.pnml:4:") and "not well-formed" in str(e)


def test_doctype_and_entities_are_refused() -> None:
    bomb = (
        '<?xml version="1.0"?>\n<!DOCTYPE pnml [\n <!ENTITY a "aaaaaaaaaa">\n'
        ' <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">\n]>\n<pnml>&b;</pnml>\n'
    )
    e = _err(bomb)
    assert "DOCTYPE" in str(e) and e.pos is not None and e.pos.line == 2
    external = '<?xml version="1.0"?>\n<!DOCTYPE pnml SYSTEM "file:///etc/passwd">\n<pnml/>\n'
    assert "DOCTYPE" in str(_err(external))


NET_HEAD = '<?xml version="1.0"?>\n<pnml>\n<net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet">\n'


@pytest.mark.parametrize(
    ("body", "line", "words"),
    [
        ('<place id="p"/>\n<arc id="a" source="p" target="nope"/>\n', 5, "unknown node 'nope'"),
        ('<place id="p"/>\n<place id="p"/>\n', 5, "duplicate id 'p'"),
        ('<place id="p"><initialMarking><text>two</text></initialMarking></place>\n', 4, "non-negative integer"),
        ('<place id="p"><initialMarking><text>-1</text></initialMarking></place>\n', 4, "non-negative integer"),
        (
            '<place id="p"/><transition id="t"/>\n<arc id="a" source="p" target="t">'
            "<inscription><text>0</text></inscription></arc>\n",
            5,
            "positive integer",
        ),
        ('<place id="p"/><place id="q"/>\n<arc id="a" source="p" target="q"/>\n', 5, "place and a transition"),
        ("<place/>\n", 4, "no id"),
        ('<place id="p"><initialMarking><text>99999999999999999999</text></initialMarking></place>\n', 4, "above the supported"),
        (
            '<place id="p"/><transition id="t"/>\n<arc id="a" source="p" target="t">'
            "<inscription><text>99999999999</text></inscription></arc>\n",
            5,
            "above the supported",
        ),
        ('<referencePlace id="r" ref="p"/>\n', 4, "not supported"),
    ],
)
def test_bad_nets_are_located(body: str, line: int, words: str) -> None:
    e = _err(NET_HEAD + body + "</net>\n</pnml>\n")
    assert e.pos is not None and e.pos.line == line, str(e)
    assert words in str(e)


def test_document_level_errors() -> None:
    assert "expected <pnml>" in str(_err("<petrinet/>"))
    assert "no <net>" in str(_err("<pnml></pnml>"))
    assert "only one net" in str(_err('<pnml><net id="a"/><net id="b"/></pnml>'))
    assert "not supported" in str(_err('<pnml><net id="a" type="http://x/symmetricnet"/></pnml>'))


def test_file_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(NetError, match="cannot read"):
        load_pnml(tmp_path / "missing.pnml")
    bad = tmp_path / "x.pnml.gz"
    bad.write_bytes(b"<pnml/>")
    with pytest.raises(NetError, match=r"x\.pnml\.gz: not gzip"):
        load_pnml(bad)
    truncated = tmp_path / "t.pnml.gz"
    truncated.write_bytes(gzip.compress(SMALL.encode())[:40])
    with pytest.raises(NetError, match="bad gzip"):
        load_pnml(truncated)


# -- generated P/T nets ------------------------------------------------------------------

_ID = st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True)


@st.composite
def pt_nets(draw: st.DrawFn, safe_ids: bool = False) -> Net:
    """P/T nets: distinct ids, optional names, weights, initial markings, no duplicate arcs."""
    xml_text = st.text(st.characters(codec="utf-8", exclude_categories=["Cs", "Cc"]) | st.sampled_from("\t\n\r"), max_size=6)
    ident = _ID if safe_ids else xml_text.filter(bool)
    ids = draw(st.lists(ident, min_size=1, max_size=12, unique=True))
    n_places = draw(st.integers(1, len(ids)))
    place_ids, trans_ids = ids[:n_places], ids[n_places:]
    names = st.none() | (_ID if safe_ids else xml_text)
    places = {
        p: Place(p, name=draw(names), initial=[{} for _ in range(draw(st.integers(0, 3)))])
        for p in place_ids
    }
    transitions = {}
    for t in trans_ids:
        ins = draw(st.lists(st.sampled_from(place_ids), unique=True, max_size=3))
        outs = draw(st.lists(st.sampled_from(place_ids), unique=True, max_size=3))
        transitions[t] = Transition(
            t,
            name=draw(names),
            inputs=[Arc(p, draw(st.integers(1, 3))) for p in ins],
            outputs=[Arc(p, draw(st.integers(1, 3))) for p in outs],
        )
    net_id = draw(_ID)
    return Net(id=net_id, places=places, transitions=transitions)


@settings(max_examples=60, deadline=None)
@given(pt_nets())
def test_generated_pt_nets_round_trip(net: Net) -> None:
    assert loads_pnml(dump_pnml(net)) == net


def test_names_xml_cannot_hold_are_refused_on_export() -> None:
    with pytest.raises(ValueError, match=r"XML 1\.0"):
        dump_pnml(Net(id="n", places={"p": Place("p", name="bell\x07")}))


@settings(max_examples=40, deadline=None)
@given(pt_nets(safe_ids=True))
def test_yaml_to_pnml_to_yaml_keeps_the_net(net: Net) -> None:
    yaml_io = pytest.importorskip("petri.yaml_io")
    from_yaml = yaml_io.loads_yaml(yaml_io.dump_yaml(net), source="gen.yaml")
    via_pnml = loads_pnml(dump_pnml(from_yaml), source="gen.pnml")
    assert via_pnml == from_yaml
    assert yaml_io.dump_yaml(via_pnml) == yaml_io.dump_yaml(from_yaml)
