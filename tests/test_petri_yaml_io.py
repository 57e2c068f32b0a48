"""The YAML net format: positions, strictness, file subnets, and load(dump(net)) == net."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from petri import NetError, dump_yaml, load, loads_yaml
from petri.model import Action, Arc, ArcKind, Net, Place, SourcePos, Transition
from petri.yaml_io import read_yaml


def problems(text: str) -> list[str]:
    _net, found = read_yaml(text, "n.yaml")
    return [str(p) for p in found]


def test_reads_the_documented_shape_with_positions() -> None:
    net = loads_yaml(
        """net: pih
places:
  start: {tokens: [{try: 0}]}
  approach: {action: {name: move_max, params: {f_max: 10, dir: "=token.dir"}}}
  done: {final: success, capacity: 1}
transitions:
  contact:
    in: [start]
    out: {approach: 2}
    inhibit: [done]
    read: [done]
    on: skill.done
    guard: "event.force > 10"
    after: 2
    priority: 1
    set: {try: token.try + 1, n: 0}
""",
        "pih.yaml",
    )
    assert net.id == "pih"
    assert list(net.places) == ["start", "approach", "done"]
    assert net.places["start"].initial == [{"try": 0}]
    assert net.places["approach"].action == Action("move_max", {"f_max": 10, "dir": "=token.dir"})
    assert net.places["done"].final == "success" and net.places["done"].capacity == 1
    t = net.transitions["contact"]
    assert t.inputs == [Arc("start")]
    assert t.outputs == [Arc("approach", 2)]
    assert t.inhibitors == [Arc("done", 1, ArcKind.INHIBITOR)]
    assert t.reads == [Arc("done", 1, ArcKind.READ)]
    assert (t.on, t.guard, t.after, t.priority) == ("skill.done", "event.force > 10", 2.0, 1)
    assert t.bindings == {"try": "token.try + 1", "n": "0"}
    assert t.pos == SourcePos("pih.yaml", 7, 3)
    assert t.inputs[0].pos == SourcePos("pih.yaml", 8, 10)
    assert t.key_pos["guard"] == SourcePos("pih.yaml", 13, 13)  # after the opening quote


def test_yaml11_words_are_plain_strings_in_keys_and_names() -> None:
    net = loads_yaml("net: n\nplaces: {on: {}, 'yes': {final: no}}\ntransitions: {t: {in: [on], out: ['yes'], on: off}}")
    assert list(net.places) == ["on", "yes"]
    assert net.places["yes"].final == "no"
    assert net.transitions["t"].on == "off"


def test_duplicate_keys_are_errors_with_positions() -> None:
    found = problems("net: n\nplaces:\n  a: {}\n  a: {tokens: 1}\ntransitions: {t: {in: [a], in: [a]}}\n")
    assert found == [
        "n.yaml:4:3: duplicate key 'a' in 'places' (first at line 3)",
        "n.yaml:5:28: duplicate key 'in' in transition 't' (first at line 5)",
    ]


def test_unknown_keys_suggest_the_nearest() -> None:
    found = problems("net: n\nplaces: {a: {tokns: 1}}\ntransitions: {t: {in: [a], gaurd: x}}\nsubnet: {}\n")
    assert found == [
        "n.yaml:2:14: unknown key 'tokns' in place 'a' (did you mean 'tokens'?)",
        "n.yaml:3:28: unknown key 'gaurd' in transition 't' (did you mean 'guard'?)",
        "n.yaml:4:1: unknown key 'subnet' in the net (did you mean 'subnets'?)",
    ]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("net: n\nplaces: {a: {tokens: -1}}", "n.yaml:2:22: place 'a': tokens must be at least 0, not -1"),
        ("net: n\nplaces: {a: {tokens: x}}", "n.yaml:2:22: place 'a': tokens must be an integer, not the scalar 'x'"),
        ("net: n\nplaces: {a: {capacity: 0}}", "n.yaml:2:24: place 'a': capacity must be at least 1, not 0"),
        ("net: n\nplaces: {a: {}}\ntransitions: {t: {in: {a: 0}}}", "n.yaml:3:27: transition 't': in: weight of 'a' must be at least 1, not 0"),
        ("net: n\nplaces: {a: {}}\ntransitions: {t: {in: [a], after: -1}}", "n.yaml:3:35: transition 't': after must be a number of seconds >= 0"),
        ("net: n\nplaces: {a: {}}\ntransitions: {t: {in: [a, a]}}", "n.yaml:3:27: transition 't': in: place 'a' listed twice (write {a: 2} for weight 2)"),
        ("net: n\nplaces: [a, b]", "n.yaml:2:9: 'places' must be a mapping, not a list"),
        ("places: {}", "n.yaml:1:1: missing key 'net' (the net id)"),
        ("net: n\nplaces: {a: {tokens: 1}\n", "n.yaml:3:1: YAML syntax error: expected ',' or '}', but got '<stream end>'"),
        ("", "n.yaml: empty file: expected a net (a mapping with 'net' and 'places')"),
    ],
)
def test_format_problems_are_one_line_with_position(text: str, message: str) -> None:
    assert message in problems(text)


def test_loads_raises_one_error_carrying_all_problems() -> None:
    with pytest.raises(NetError) as err:
        loads_yaml("net: n\nplaces: {a: {tokns: 1}, b: {capcity: 2}}", "n.yaml")
    assert len(err.value.problems) == 2
    assert str(err.value).startswith("n.yaml:2:14: unknown key 'tokns'")
    assert "(and 1 more problems)" in str(err.value)


def test_unsafe_tags_are_refused() -> None:
    found = problems("net: n\nplaces: {a: {tokens: [{x: !!python/object/apply:os.system [echo hi]}]}}")
    assert found == [
        "n.yaml:2:27: place 'a': tokens[0].x: tag tag:yaml.org,2002:python/object/apply:os.system"
        " is not allowed (plain YAML data only)"
    ]


def test_file_subnets_are_relative_to_the_including_file(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "recovery.yaml").write_text(
        "net: recovery\nplaces: {a: {tokens: 1}, b: {final: ok}}\ntransitions: {t: {in: [a], out: [b]}}\n"
    )
    (tmp_path / "main.yaml").write_text(
        "net: main\nplaces: {r: {subnet: rec, tokens: 1}, d: {}}\n"
        "transitions: {t: {in: [r], out: [d], on: ok}}\nsubnets: {rec: {file: sub/recovery.yaml}}\n"
    )
    net = load(tmp_path / "main.yaml")
    assert net.subnets["rec"].id == "recovery"
    assert net.subnets["rec"].places["a"].pos == SourcePos(str(tmp_path / "sub" / "recovery.yaml"), 2, 10)


def test_subnet_file_cycles_and_missing_files_are_reported(tmp_path: Path) -> None:
    (tmp_path / "a.yaml").write_text("net: a\nplaces: {p: {}}\nsubnets: {b: {file: b.yaml}, c: {file: nope.yaml}}\n")
    (tmp_path / "b.yaml").write_text("net: b\nplaces: {p: {}}\nsubnets: {a: {file: a.yaml}}\n")
    with pytest.raises(NetError) as err:
        load(tmp_path / "a.yaml")
    messages = [p.message for p in err.value.problems]
    assert "subnet 'a': file a.yaml includes itself (cycle of subnet files)" in messages
    assert any(m.startswith("subnet 'c': no such file nope.yaml") for m in messages)


def test_unreadable_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(NetError) as err:
        load(tmp_path / "missing.yaml")
    assert str(err.value).startswith(str(tmp_path / "missing.yaml") + ": cannot read")


def test_dump_writes_the_compact_forms() -> None:
    net = loads_yaml("net: n\nplaces: {a: {tokens: 2}, b: {tokens: [{x: 1}]}}\ntransitions: {t: {in: {a: 2}, out: [b]}}")
    text = dump_yaml(net)
    assert "tokens: 2" in text
    assert "a: 2" in text
    assert loads_yaml(text) == net


# -- property: load(dump(net)) == net --------------------------------------------------------

ids = st.from_regex(r"[A-Za-z_][A-Za-z0-9_.\-]{0,8}", fullmatch=True)
# printable text: YAML cannot carry every control character verbatim
text = st.text(st.characters(codec="utf-8", categories=["L", "N", "P", "S", "Zs"]), max_size=12)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=False, allow_infinity=False),
    text,
)
token_data = st.dictionaries(ids, st.one_of(scalars, st.lists(scalars, max_size=3)), max_size=3)


@st.composite
def nets(draw: st.DrawFn, depth: int = 0) -> Net:
    net = Net(draw(ids))
    pids = draw(st.lists(ids, min_size=1, max_size=5, unique=True))
    for pid in pids:
        net.places[pid] = Place(
            pid,
            name=draw(st.one_of(st.none(), text)),
            initial=draw(st.one_of(st.lists(st.just({}), max_size=3), st.lists(token_data, max_size=2))),
            capacity=draw(st.one_of(st.none(), st.integers(1, 9))),
            action=draw(
                st.one_of(
                    st.none(),
                    st.builds(Action, ids, st.dictionaries(ids, st.one_of(scalars, st.lists(scalars, max_size=2)), max_size=2)),
                )
            ),
            final=draw(st.one_of(st.none(), ids)),
        )
    arcs = st.lists(st.sampled_from(pids), max_size=3, unique=True)
    weight = st.integers(1, 4)
    for tid in draw(st.lists(ids, max_size=4, unique=True)):
        net.transitions[tid] = Transition(
            tid,
            name=draw(st.one_of(st.none(), text)),
            inputs=[Arc(p, draw(weight)) for p in draw(arcs)],
            outputs=[Arc(p, draw(weight)) for p in draw(arcs)],
            inhibitors=[Arc(p, draw(weight), ArcKind.INHIBITOR) for p in draw(arcs)],
            reads=[Arc(p, draw(weight), ArcKind.READ) for p in draw(arcs)],
            on=draw(st.one_of(st.none(), ids)),
            guard=draw(st.one_of(st.none(), text)),
            after=draw(st.one_of(st.none(), st.floats(0, 1e6, allow_nan=False))),
            priority=draw(st.integers(-5, 5)),
            bindings=draw(st.dictionaries(ids, text, max_size=2)),
        )
    kinds = st.sampled_from(["events", "functions", "variables", "actions"])
    net.uses = draw(st.dictionaries(kinds, st.lists(ids, min_size=1, max_size=3), max_size=2))
    if depth < 1:
        for sid in draw(st.lists(ids, max_size=2, unique=True)):
            net.subnets[sid] = draw(nets(depth + 1))
    return net


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(nets())
def test_yaml_round_trip_is_identity(net: Net) -> None:
    assert loads_yaml(dump_yaml(net)) == net
