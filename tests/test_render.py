"""``cell net render`` and the marking replay from a run log (:mod:`controller.observe.netpicture`,
:mod:`petri.render`). The replay is checked against a live run in tests/test_monitor.py."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import petri
from controller.observe.netpicture import ReplayError, marking_at
from petri.render import layout, render_svg

ROOT = Path(__file__).resolve().parents[1]
NET = ROOT / "cells" / "nets" / "pih_insert.yaml"
CELL = ROOT / "cells" / "pih_single_arm.yaml"


def cell(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "controller.cli.main", *args], capture_output=True, text=True, timeout=60)


def _rec(t: float, type_: str, **data: object) -> dict:
    return {"seq": 0, "wall": 0.0, "t": t, "type": type_, **data}


def _log() -> list[dict]:
    tok = {"try": 0, "adj": 0}
    return [
        _rec(0.0, "cycle", cycle=0),
        _rec(2.0, "firing", name="t1_contact", path="pih_insert", consumed={"s1_approach": [tok]}, produced={"s1_settle": [tok]}),
        _rec(2.5, "firing", name="t1_classified", path="pih_insert", consumed={"s1_settle": [tok]},
             produced={"s2_orient": [{**tok, "o": 3}]}),
        _rec(3.0, "firing", name="t2_oriented", path="pih_insert", consumed={"s2_orient": [{**tok, "o": 3}]},
             produced={"s3_lateral": [{**tok, "o": 3}]}),
        _rec(3.1, "firing", name="t3_found", path="pih_insert", consumed={"s3_lateral": [{**tok, "o": 3}]},
             produced={"s4_align": [{**tok, "o": 3}]}),
        _rec(3.2, "firing", name="t4_aligned", path="pih_insert", consumed={"s4_align": [{**tok, "o": 3}]},
             produced={"s5_insert": [{**tok, "o": 3}]}),
        _rec(4.0, "firing", name="t8_jammed", path="pih_insert", consumed={"s5_insert": [{**tok, "o": 3}]},
             produced={"s8_adjust": [{**tok, "o": 3}]}),
        _rec(4.5, "firing", name="r_classified", path="pih_insert/s8_adjust", consumed={"r0_settle": [{**tok, "o": 3}]},
             produced={"r1_center": [{"try": 0, "adj": 1, "o": 3, "move": "+x"}]}),
        _rec(6.0, "firing", name="t9_centered", path="pih_insert", consumed={"s8_adjust": [{**tok, "o": 3}]},
             produced={"inserted": [{**tok, "o": 3}]}),
        _rec(6.0, "cycle.end", cycle=0, outcome="success"),
        _rec(0.0, "cycle", cycle=1),
    ]


def test_replay_follows_firings_into_and_out_of_a_subnet() -> None:
    net = petri.load(NET)
    assert marking_at(net, _log(), 0, 0.0) == ({"s1_approach": [{"try": 0, "adj": 0}]}, 0)
    assert marking_at(net, _log(), 0, 2.7)[0] == {"s2_orient": [{"try": 0, "adj": 0, "o": 3}]}
    m, fired = marking_at(net, _log(), 0, 4.0)
    assert fired == 6
    assert m == {"s8_adjust": [{"try": 0, "adj": 0, "o": 3}], "s8_adjust.r0_settle": [{"try": 0, "adj": 0, "o": 3}]}
    m, _ = marking_at(net, _log(), 0, 5.0)
    assert m["s8_adjust.r1_center"] == [{"try": 0, "adj": 1, "o": 3, "move": "+x"}] and "s8_adjust.r0_settle" not in m
    assert marking_at(net, _log(), 0)[0] == {"inserted": [{"try": 0, "adj": 0, "o": 3}]}
    assert marking_at(net, _log(), 1)[0] == {"s1_approach": [{"try": 0, "adj": 0}]}
    with pytest.raises(ReplayError, match="cycle 7"):
        marking_at(net, _log(), 7)


def test_svg_highlights_marked_places_and_labels_guards() -> None:
    net = petri.load(NET)
    svg = render_svg(net, {"s3_lateral": [{"o": 7}], "s8_adjust.r1_center": [{}]})
    root = ET.fromstring(svg)  # well-formed XML
    ns = "{http://www.w3.org/2000/svg}"
    texts = [t.text for t in root.iter(f"{ns}text")]
    assert "t3_found" in texts and "[event.found]" in texts and "on skill.done" in texts
    assert '{"o":7}' in texts and "r1_center: 1" in texts
    marked = [c for c in root.iter(f"{ns}circle") if c.get("fill") == "#ffd54f"]
    assert len(marked) == 2  # s3_lateral, and s8_adjust whose subnet holds a token
    # the initial marking by default: s1_approach only
    root = ET.fromstring(render_svg(net))
    assert len([c for c in root.iter(f"{ns}circle") if c.get("fill") == "#ffd54f"]) == 1


def test_layout_puts_every_node_once_and_outcomes_last() -> None:
    net = petri.load(NET)
    lay = layout(net)
    assert set(lay.places) == set(net.places) and set(lay.transitions) == set(net.transitions)
    xs = {p: x for p, (x, _) in lay.places.items()}
    assert xs["inserted"] == xs["failed"] == max(xs.values())
    assert xs["s1_approach"] == min(xs.values())
    assert len(set(lay.places.values()) | set(lay.transitions.values())) == len(net.places) + len(net.transitions)


def test_cli_renders_svg_and_png_from_a_cell_and_a_run(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "events.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _log()))
    svg = tmp_path / "n.svg"
    p = cell("net", "render", str(CELL), "--run", str(run), "--at", "2.7", "-o", str(svg))
    assert p.returncode == 0, p.stderr
    assert '{"adj":0,"o":3,"try":0}' in svg.read_text()
    png = tmp_path / "n.png"
    p = cell("net", "render", str(NET), "-o", str(png))
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args, part", [
    (["-o", "x.pdf"], "must end in .svg or .png"),
    (["--at", "3", "-o", "x.svg"], "need --run"),
    (["--run", ".", "-o", "x.svg"], "no events.jsonl"),
    (["--run", "RUN", "--cycle", "4", "-o", "x.svg"], "cycle 4 is not in the run log"),
])
def test_cli_errors_are_one_line(tmp_path: Path, args: list[str], part: str) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "events.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _log()))
    args = [str(run) if a == "RUN" else a for a in args]
    p = cell("net", "render", str(NET), *args)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and part in p.stderr, p.stderr


def test_bad_net_file_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("net: x\nplaces: [1, 2\n")
    p = cell("net", "render", str(bad), "-o", str(tmp_path / "x.svg"))
    assert p.returncode == 2 and "bad.yaml" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


PNML = """<?xml version="1.0"?>
<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">
  <net id="tiny" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">
    <place id="a"><initialMarking><text>2</text></initialMarking></place>
    <place id="b"/>
    <transition id="t"/>
    <arc id="e1" source="a" target="t"/><arc id="e2" source="t" target="b"/>
  </page></net>
</pnml>
"""


def test_cli_renders_a_gzipped_pnml_net(tmp_path: Path) -> None:
    import gzip

    src = tmp_path / "tiny.pnml.gz"
    src.write_bytes(gzip.compress(PNML.encode()))
    out = tmp_path / "tiny.svg"
    p = cell("net", "render", str(src), "-o", str(out))
    assert p.returncode == 0, p.stderr
    root = ET.fromstring(out.read_text())
    texts = [t.text for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "a" in texts and "b" in texts and "t" in texts and "2" in texts
