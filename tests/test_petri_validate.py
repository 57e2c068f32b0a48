"""Validation of nets and the ``cell validate`` command: every problem, located."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from controller.cli.main import main
from petri import Environment, validate

DATA = Path(__file__).parent / "data"


def check(tmp_path: Path, text: str, env: Environment | None = None) -> list[str]:
    path = tmp_path / "n.yaml"
    path.write_text(text)
    return [str(p).replace(str(tmp_path) + "/", "") for p in validate(path, env)]


def test_valid_net_has_no_problems() -> None:
    assert validate(DATA / "petri_seed002.yaml") == []


def test_reports_every_semantic_problem_with_its_position(tmp_path: Path) -> None:
    found = check(
        tmp_path,
        """net: n
uses: {events: [skill.done], functions: [classify]}
places:
  a: {tokens: 1, capacity: 2}
  b: {action: move}
  lonely: {}
  c: {subnet: recovry}
  t: {}
transitions:
  t: {in: [a, nowhere], out: [b]}
  u: {in: [b], out: [c, t], on: skill.dnoe, guard: "clasify('x') == 1"}
  v: {in: [c], out: [a], on: skill.done, after: 1, guard: "event.x >"}
  w: {out: [a]}
  x: {in: [a], out: [a], set: {n: "wrist.force + 1"}}
subnets:
  recovery: {places: {p: {final: ok}}}
""",
    )
    assert found == [
        "n.yaml:5:15: place 'b': unknown action 'move' (declare it in uses.actions or register it with the host)",
        "n.yaml:6:3: place 'lonely' is not connected to any transition",
        "n.yaml:7:15: place 'c': unknown subnet 'recovry' (did you mean 'recovery'?)",
        "n.yaml:8:3: id 't' names both a place and a transition",
        "n.yaml:10:15: transition 't': input arc to unknown place 'nowhere'",
        "n.yaml:11:33: transition 'u': unknown event type 'skill.dnoe' (did you mean 'skill.done'?)"
        " (declare it in uses.events, or it is an outcome of a subnet it consumes from)",
        "n.yaml:11:53: transition 'u': guard: unknown function 'clasify' (did you mean 'classify'?)"
        " (declare it in uses.functions or register it with the host)",
        "n.yaml:12:49: transition 'v': 'on' and 'after' exclude each other",
        "n.yaml:12:60: transition 'v': guard: syntax error in expression: invalid syntax",
        "n.yaml:13:3: transition 'w' has no input places and waits for no event or time: it would fire forever",
        "n.yaml:14:36: transition 'x': set.n: unknown variable 'wrist'"
        " (declare it in uses.variables or register it with the host)",
    ]


def test_subnet_cycles_are_reported(tmp_path: Path) -> None:
    found = check(
        tmp_path,
        """net: n
places: {a: {tokens: 1, subnet: x}, b: {}}
transitions: {t: {in: [a], out: [b], on: done}}
subnets:
  x:
    places: {p: {tokens: 1, subnet: y}, q: {final: done}}
    transitions: {t: {in: [p], out: [q], on: done}}
  y:
    places: {p: {tokens: 1, subnet: x}, q: {final: done}}
    transitions: {t: {in: [p], out: [q], on: done}}
""",
    )
    assert "n.yaml:6:37: place 'p': subnet 'y' runs itself (subnet cycle)" in found
    assert "n.yaml:9:37: place 'p': subnet 'x' runs itself (subnet cycle)" in found


def test_subnet_outcomes_are_events_of_the_transitions_leaving_it(tmp_path: Path) -> None:
    text = """net: n
places: {a: {tokens: 1, subnet: r}, b: {}, c: {tokens: 1}}
transitions:
  ok: {in: [a], out: [b], on: recovered}
  elsewhere: {in: [c], out: [b], on: recovered}
subnets:
  r: {places: {p: {tokens: 1}, q: {final: recovered}}, transitions: {t: {in: [p], out: [q]}}}
"""
    found = check(tmp_path, text)
    assert len(found) == 1 and found[0].startswith("n.yaml:5:38: transition 'elsewhere': unknown event type 'recovered'")


def test_host_environment_supplies_names_and_must_provide_declared_ones(tmp_path: Path) -> None:
    text = """net: n
uses: {events: [contact]}
places: {a: {tokens: 1}, b: {}}
transitions:
  t: {in: [a], out: [b], on: operator.resume, guard: "wrench.norm > 10 and ok()"}
"""
    env = Environment().event("operator.resume").variable("wrench", None)
    env.function("ok", lambda: True)
    assert check(tmp_path, text, env) == [
        "n.yaml:2:17: net 'n' uses event 'contact', which the host does not provide"
    ]


def test_format_and_semantic_problems_together(tmp_path: Path) -> None:
    found = check(tmp_path, "net: n\nplaces: {a: {tokens: 1}, a: {}}\ntransitions: {t: {in: [a], out: [b], gard: x}}\n")
    assert found == [
        "n.yaml:2:26: duplicate key 'a' in 'places' (first at line 2)",
        "n.yaml:3:34: transition 't': output arc to unknown place 'b'",
        "n.yaml:3:38: unknown key 'gard' in transition 't' (did you mean 'guard'?)",
    ]


# -- the command --------------------------------------------------------------------------


def test_cli_ok_exit_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["validate", str(DATA / "petri_seed002.yaml")]) == 0
    assert capsys.readouterr().out.strip().endswith("petri_seed002.yaml: ok")


def test_cli_prints_every_problem_and_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("net: n\nplaces: {a: {tokns: 1}}\ntransitions: {t: {in: [a], out: [zz]}}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "controller.cli.main", "validate", str(bad), str(DATA / "petri_seed002.yaml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout.splitlines() == [
        f"{bad}:2:14: unknown key 'tokns' in place 'a' (did you mean 'tokens'?)",
        f"{bad}:3:34: transition 't': output arc to unknown place 'zz'",
        f"{DATA / 'petri_seed002.yaml'}: ok",
    ]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("missing.yaml", None, "missing.yaml: cannot read: No such file or directory"),
        ("net.txt", "x", "net.txt: unknown net file type: expected .yaml, .yml, .pnml or .pnml.gz"),
        ("bin.yaml", b"\xff\xfe\x00", "bin.yaml:1:1: not UTF-8 text"),
        ("broken.pnml", "<pnml><net", "broken.pnml:1:"),
    ],
)
def test_cli_bad_files_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: str | bytes | None, expected: str
) -> None:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    assert main(["validate", str(path)]) == 2
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    assert out[0].replace(str(tmp_path) + "/", "").startswith(expected)


def test_cli_accepts_pnml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "n.pnml"
    path.write_text(
        '<?xml version="1.0"?>\n<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml">'
        '<net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">'
        '<place id="p"><initialMarking><text>1</text></initialMarking></place>'
        '<place id="q"/><transition id="t"/>'
        '<arc id="a1" source="p" target="t"/><arc id="a2" source="t" target="q"/>'
        "</page></net></pnml>\n"
    )
    assert main(["validate", "-q", str(path)]) == 0
    assert capsys.readouterr().out == ""


def test_subnet_outcome_nobody_awaits_is_reported(tmp_path: Path) -> None:
    text = """net: n
places: {a: {tokens: 1, subnet: r}, b: {}}
transitions:
  ok: {in: [a], out: [b], on: recovered}
subnets:
  r:
    places: {p: {tokens: 1}, q: {final: recovered}, z: {final: gave_up}}
    transitions: {t: {in: [p], out: [q]}, u: {in: [p], out: [z]}}
"""
    assert check(tmp_path, text) == [
        "n.yaml:2:33: place 'a': outcome 'gave_up' of subnet 'r' is awaited by no transition"
        " leaving the place (add one with on: gave_up)"
    ]
    # a timeout leaving the place handles whatever else happens
    assert check(tmp_path, text.replace("  ok:", "  late: {in: [a], out: [b], after: 9}\n  ok:")) == []


def test_positions_inside_block_scalar_expressions(tmp_path: Path) -> None:
    text = """net: n
places: {a: {tokens: 1}, b: {}}
transitions:
  t:
    in: [a]
    out: [b]
    guard: |
      token.x > 1
        and nope(2)
"""
    assert check(tmp_path, text) == [
        "n.yaml:9:13: transition 't': guard: unknown function 'nope'"
        " (declare it in uses.functions or register it with the host)"
    ]


def test_event_in_a_transition_without_on_is_reported(tmp_path: Path) -> None:
    text = "net: n\nplaces: {a: {tokens: 1}, b: {}}\ntransitions: {t: {in: [a], out: [b], guard: event.x > 1}}\n"
    assert check(tmp_path, text) == [
        "n.yaml:3:45: transition 't': guard reads 'event', but the transition waits for none (no 'on')"
    ]
